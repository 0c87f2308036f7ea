"""The HIL rig in software (paper §6): the plant and the exported controller in two processes, UDP every 1 ms.

:mod:`efclab.rig.datagram` documents the datagrams, :mod:`efclab.rig.controller` is the controller process,
:mod:`efclab.rig.plant` the plant side and the run report, :mod:`efclab.rig.commands` the ``rig`` verb.
"""
