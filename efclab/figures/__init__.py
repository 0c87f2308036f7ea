"""The figures of efclab, each drawn by one function from the saved-results table it shows (docs/results.md).

A ``plot_*`` function draws into axes it is given, so the PDF report (its pages) and the verbs' PNGs draw the same
figure from the same function (python-control's ``response.to_pandas()`` + ``plot`` pattern). The tables are the
CSV formats of the results folder; nothing here simulates.
"""
