import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from efclab.errors import InputError
from efclab.fileio import atomic_path, data_directory, read_text_file, sha256_of_file, write_json_atomic
from efclab.identify.measurements import COLUMNS, read_test_csv
from efclab.metrics.record import read_acceleration_csv
from efclab.reports.results import read_csv as read_results_csv


def test_atomic_write_leaves_nothing_when_the_writer_fails(tmp_path):
    destination = tmp_path / "out.json"
    with pytest.raises(RuntimeError), atomic_path(destination) as temporary:
        temporary.write_text("half")
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_replaces_and_hash_is_stable(tmp_path):
    destination = tmp_path / "out.json"
    write_json_atomic(destination, {"a": 1})
    write_json_atomic(destination, {"a": 2})
    assert json.loads(destination.read_text()) == {"a": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]
    assert sha256_of_file(destination) == sha256_of_file(destination)
    assert len(sha256_of_file(destination)) == 64


def test_missing_data_directory_is_an_input_error(monkeypatch, tmp_path):
    monkeypatch.setenv("EFCLAB_DATA", str(tmp_path / "nowhere"))
    with pytest.raises(InputError, match="nowhere"):
        data_directory()


def test_atomic_write_gives_ordinary_permissions(tmp_path):
    import os

    destination = tmp_path / "out.txt"
    write_json_atomic(destination, {})
    umask = os.umask(0)
    os.umask(umask)
    assert destination.stat().st_mode & 0o777 == 0o666 & ~umask


# Property-based: the CSV readers of users' files (damper tests, acceleration records, results tables) give a
# result or an InputError (one line) for any bytes and any table of floats, never another exception.

PROPERTY = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _read_all(path):
    """Every reader on one file: each returns or raises InputError with a one-line message."""
    readers = (
        lambda: read_text_file(path),
        lambda: read_test_csv(path),
        lambda: read_acceleration_csv(path),
        lambda: read_acceleration_csv(path, "acceleration_m_per_s2"),
        lambda: read_results_csv(path, required=("strategy", "frequency_Hz"), numeric=("frequency_Hz",)),
    )
    for reader in readers:
        try:
            reader()
        except InputError as error:
            assert "\n" not in str(error) and str(path) in str(error)


@PROPERTY
@given(content=st.binary(max_size=2000))
def test_any_bytes_give_a_result_or_an_input_error(tmp_path, content):
    path = tmp_path / "file.csv"
    path.write_bytes(content)
    _read_all(path)


@PROPERTY
@given(content=st.binary(max_size=2000), bom=st.booleans())
def test_any_source_text_gives_a_test_or_an_input_error(tmp_path, content, bom):
    from efclab.identify.convert import read_source_text

    path = tmp_path / "5mm3Hz0x5A.txt"  # the source's naming: 5 mm, 3 Hz, 0.5 A
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + content)
    try:
        test, name = read_source_text(path)
    except InputError as error:
        assert "\n" not in str(error) and str(path) in str(error)
    else:
        assert name.current_A == 0.5 and test.sample_count >= 10


@PROPERTY
@given(
    header=st.sampled_from([COLUMNS, ("time_s", "acceleration_m_per_s2"), ("strategy", "frequency_Hz"), COLUMNS[:3]]),
    rows=st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=6), max_size=40),
    bom=st.booleans(),
)
def test_any_table_of_floats_gives_a_result_or_an_input_error(tmp_path, header, rows, bom):
    text = ",".join(header) + "\n" + "".join(",".join(repr(value) for value in row) + "\n" for row in rows)
    path = tmp_path / "table.csv"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8"))
    _read_all(path)


@PROPERTY
@given(
    time_step_s=st.floats(min_value=1e-4, max_value=1e-2),
    values=st.lists(st.floats(min_value=-1e3, max_value=1e3), min_size=10, max_size=200),
)
def test_a_well_formed_record_is_read_back_with_or_without_a_byte_order_mark(tmp_path, time_step_s, values):
    lines = ["time_s,acceleration_m_per_s2"] + [f"{i * time_step_s!r},{v!r}" for i, v in enumerate(values)]
    for prefix in (b"", b"\xef\xbb\xbf"):
        path = tmp_path / "record.csv"
        path.write_bytes(prefix + ("\n".join(lines) + "\n").encode("utf-8"))
        try:
            record = read_acceleration_csv(path)
        except InputError as error:  # float rounding of the time stamps may make the sampling look uneven
            assert "non-uniform sampling" in str(error)
            continue
        assert record.column == "acceleration_m_per_s2" and list(record.acceleration_m_per_s2) == values


def test_text_reader_refuses_folders_binary_and_utf16_in_one_line(tmp_path):
    (tmp_path / "folder").mkdir()
    (tmp_path / "binary").write_bytes(b"abc\x00def")
    (tmp_path / "utf16").write_bytes("time_s\n".encode("utf-16"))
    (tmp_path / "latin1").write_bytes("caf\xe9".encode("latin-1"))
    (tmp_path / "bom").write_bytes(b"\xef\xbb\xbftime_s\n")
    for name, message in [("folder", "is a folder"), ("binary", "binary"), ("utf16", "UTF-16"), ("latin1", "UTF-8")]:
        with pytest.raises(InputError, match=message):
            read_text_file(tmp_path / name, "test file")
    assert read_text_file(tmp_path / "bom") == "time_s\n"


def test_json_text_writes_null_for_non_finite_numbers():
    import math

    import numpy as np

    from efclab.fileio import json_text

    payload = {"fit": math.nan, "peak": np.float64(np.inf), "values": np.array([1.0, -np.inf]), "count": np.int64(3)}
    assert json.loads(json_text(payload)) == {"fit": None, "peak": None, "values": [1.0, None], "count": 3}


def test_output_checks_refuse_folders_files_in_the_way_and_foreign_extensions(tmp_path):
    from efclab.fileio import check_output_file, check_output_folder, check_plot_file

    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a folder"):
        check_output_file(tmp_path / "folder")
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_output_file(tmp_path / "file" / "deeper" / "x.csv")
    with pytest.raises(InputError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "file")
    with pytest.raises(InputError, match="unsupported file extension"):
        check_plot_file(tmp_path / "figure.xyz")
    assert check_plot_file(tmp_path / "new" / "figure.png") == tmp_path / "new" / "figure.png"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["file", "folder"]  # the checks wrote nothing


@PROPERTY
@given(
    cells=st.lists(
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.sampled_from(["", " ", "nan", "NaN", " 1e3 ", "1_000", "+.5", "-0", "0x10", "1;5", "inf", "abc"]),
        ),
        min_size=1,
        max_size=30,
    ),
    optional=st.booleans(),
)
def test_a_results_column_reads_as_its_cells_read_one_by_one(tmp_path, cells, optional):
    """The results reader's one-pass reading of a numeric column gives parse_number's number for every cell, or the
    error that reading the cells one by one names first (row and column)."""
    import math

    from efclab.fileio import parse_number

    path = tmp_path / "results.csv"
    path.write_text("label,value\n" + "".join(f"r{index},{cell}\n" for index, cell in enumerate(cells)))
    expected, first_error = [], None
    for index, cell in enumerate(cells):
        try:
            if not optional and cell.strip().lower() in ("", "nan"):
                raise InputError(f"{path}: row {index + 2}, column 'value': empty or NaN")
            expected.append(parse_number(cell, path, index + 2, "'value'", allow_empty=optional))
        except InputError as error:
            first_error = str(error)
            break
    keyword = {"optional_numeric": ["value"]} if optional else {"numeric": ["value"]}
    if first_error is not None:
        with pytest.raises(InputError) as caught:
            read_results_csv(path, ["label", "value"], **keyword)
        assert str(caught.value) == first_error
    else:
        values = read_results_csv(path, ["label", "value"], **keyword)["value"].tolist()
        assert len(values) == len(expected)
        for value, reference in zip(values, expected, strict=True):
            assert (math.isnan(value) and math.isnan(reference)) or value == reference
