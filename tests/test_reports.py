"""read_report reads a complete udviz report exactly, and refuses anything else by name."""

from __future__ import annotations

import csv
import io
import math
import re

import numpy as np
import pandas as pd
import pytest

import udviz
from udviz import helicopter_pid, read_report
from udviz.search import SearchResult, ud_search

VERSION = udviz.__version__
GAINS = ["k_ele_p", "k_ele_d", "k_ele_i", "k_pit_p", "k_pit_d", "k_pit_i"]


@pytest.fixture(scope="module")
def report_text(tmp_path_factory) -> str:
    """A 301-run report, as to_csv writes it."""
    path = ud_search(helicopter_pid(), 301).to_csv(tmp_path_factory.mktemp("r") / "r.csv")
    return path.read_text()


def _header_lines(text: str) -> int:
    return sum(1 for line in text.split("\n") if line.startswith("#"))


def _refused(tmp_path, text: str | bytes, message: str) -> None:
    """``text`` as a file is refused with exactly ``message`` (``{path}`` filled in)."""
    path = tmp_path / "r.csv"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    expected = message.format(path=path)
    with pytest.raises(ValueError, match=r"^report ") as info:
        read_report(path)
    assert str(info.value) == expected


def _replace_cell(text: str, row: int, column: str, value: str) -> tuple[str, int]:
    """``text`` with one cell of 1-based ``row`` replaced, and that row's line number."""
    lines = text.split("\n")
    h = _header_lines(text)
    columns = next(csv.reader([lines[h]]))
    cells = next(csv.reader([lines[h + row]]))
    cells[columns.index(column)] = value
    out = io.StringIO()
    csv.writer(out, lineterminator="").writerow(cells)
    lines[h + row] = out.getvalue()
    return "\n".join(lines), h + row + 1


def test_round_trip_is_exact_with_inf_nan_and_booleans(report_text, tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(report_text)
    back = read_report(path)
    again = back.to_csv(tmp_path / "again.csv")
    assert again.read_text() == report_text  # byte for byte
    assert len(back.runs) == 301 and back.gains == GAINS
    assert back.runs["diverged"].dtype == bool and back.runs["feasible"].dtype == bool
    assert back.runs["diverged"].sum() > 0  # the diverged rows have blank metric cells
    assert np.isinf(back.runs.loc[back.runs["diverged"], "cost"]).all()
    assert back.runs.loc[back.runs["diverged"], "itae_ele"].isna().all()


def test_gains_are_a_json_list_and_a_comma_in_a_name_survives(tmp_path):
    runs = pd.DataFrame({"stage": [1, 1], "run": [1, 2], "a,b": [0.1, 0.2], "c": [3.0, 4.0],
                         "cost": [1.5, math.inf], "diverged": [False, True],
                         "feasible": [True, False], "rank": [1, 2]})
    result = SearchResult(runs, ["a,b", "c"], {"total": 0.5},
                          {"udviz_version": VERSION, "runs": 2})
    path = result.to_csv(tmp_path / "r.csv")
    assert '# gains: ["a,b", "c"]\n' in path.read_text()
    back = read_report(path)
    assert back.gains == ["a,b", "c"] and back.timings == {"total": 0.5}
    pd.testing.assert_frame_equal(back.runs, runs, check_exact=True)


def test_the_older_comma_form_of_gains_reads(report_text, tmp_path):
    old = report_text.replace('# gains: ["k_ele_p", "k_ele_d", "k_ele_i", "k_pit_p", '
                              '"k_pit_d", "k_pit_i"]',
                              '# gains: "k_ele_p,k_ele_d,k_ele_i,k_pit_p,k_pit_d,k_pit_i"')
    assert old != report_text
    (tmp_path / "old.csv").write_text(old)
    (tmp_path / "new.csv").write_text(report_text)
    a, b = read_report(tmp_path / "old.csv"), read_report(tmp_path / "new.csv")
    assert a.gains == b.gains == GAINS
    pd.testing.assert_frame_equal(a.runs, b.runs, check_exact=True)


def test_a_report_from_before_udviz_version_still_reads(report_text, tmp_path):
    text = report_text.replace(f'# udviz_version: "{VERSION}"\n', "")
    assert text != report_text
    (tmp_path / "r.csv").write_text(text)
    back = read_report(tmp_path / "r.csv")
    assert "udviz_version" not in back.info and len(back.runs) == 301


def test_a_csv_that_is_not_a_report(tmp_path):
    _refused(tmp_path, "a,b\n1,2\n",
             "report {path}: not a udviz report (no '# key: value' header lines)")


def test_an_empty_file(tmp_path):
    _refused(tmp_path, "", "report {path}: not a udviz report (no '# key: value' header lines)")


def test_a_binary_file(tmp_path):
    _refused(tmp_path, b"\x89PNG\r\n\x1a\n\xff\xfe", "report {path}: not a udviz report (not "
                                                     "UTF-8 text)")


@pytest.mark.parametrize("key", ["gains", "runs"])
def test_a_header_without_gains_or_runs(report_text, tmp_path, key):
    text = re.sub(rf"^# {key}: .*\n", "", report_text, flags=re.M)
    assert text != report_text
    _refused(tmp_path, text, f"report {{path}}: not a udviz report (its header has no "
                             f"{key!r} line)")


def test_a_header_line_with_broken_json(report_text, tmp_path):
    lines = report_text.split("\n")
    number = next(i for i, line in enumerate(lines, 1) if line.startswith("# ranges: "))
    assert number == 3
    _refused(tmp_path, report_text.replace('# ranges: {"k_ele_p"', '# ranges: {k_ele_p"'),
             "report {path}, line 3: malformed header line: the value of 'ranges' is not "
             "JSON (Expecting property name enclosed in double quotes, column 2)")


def test_a_header_line_that_is_not_key_value(report_text, tmp_path):
    text = report_text.replace("# seed: 0\n", "#seed 0\n")
    number = text.split("\n").index("#seed 0") + 1
    _refused(tmp_path, text, f"report {{path}}, line {number}: malformed header line "
                             "'#seed 0' (it must be '# key: value', the value JSON)")


def test_a_repeated_header_key(report_text, tmp_path):
    _refused(tmp_path, "# seed: 0\n" + report_text, "report {path}, line 10: malformed "
                                                   "header: the key 'seed' is repeated")


@pytest.mark.parametrize(("value", "what"), [
    ("[]", "'gains' must be a list of different, non-empty gain names"),
    ('["a", "a"]', "'gains' must be a list of different, non-empty gain names"),
    ("3", "'gains' must be a list of different, non-empty gain names"),
])
def test_bad_gains_in_the_header(report_text, tmp_path, value, what):
    text = re.sub(r"^# gains: .*$", f"# gains: {value}", report_text, flags=re.M)
    line = _line_of(text, "# gains: ")
    _refused(tmp_path, text, f"report {{path}}, line {line}: malformed header: {what}")


def _line_of(text: str, start: str) -> int:
    """The 1-based number of the first line of ``text`` starting with ``start``."""
    return next(k for k, line in enumerate(text.split("\n"), start=1)
                if line.startswith(start))


@pytest.mark.parametrize("value", ['"301"', "-1", "true", "3.0"])
def test_bad_runs_in_the_header(report_text, tmp_path, value):
    text = report_text.replace("# runs: 301\n", f"# runs: {value}\n")
    got = repr(__import__("json").loads(value))
    _refused(tmp_path, text, f"report {{path}}: malformed header: 'runs' must be a count "
                             f">= 0, got {got}")


@pytest.mark.parametrize("dropped", [["cost"], ["stage", "rank"], ["k_pit_d"], ["diverged"],
                                     ["feasible"], ["run"]])
def test_missing_columns(tmp_path, dropped):
    result = ud_search(helicopter_pid(), 7)
    result.runs = result.runs.drop(columns=dropped)
    path = result.to_csv(tmp_path / "r.csv")
    h = _header_lines(path.read_text())
    names = ", ".join(repr(c) for c in ["stage", "run", *GAINS, "cost", "diverged",
                                        "feasible", "rank"] if c in dropped)
    _refused(tmp_path, path.read_text(),
             f"report {{path}}, line {h + 1}: missing columns {names} (a report has stage, "
             f"run, {', '.join(GAINS)}, cost, diverged, feasible, rank)")


def test_cut_short_after_3000_bytes(report_text, tmp_path):
    cut = report_text[:3000]
    last = cut.split("\n")[-1]
    rows = cut.count("\n") - _header_lines(report_text)  # the column line, whole rows
    assert rows >= 2  # whole rows, then a partial one: read as rows + 1 runs before
    cells = len(next(csv.reader([last])))
    assert 1 <= cells < 36
    _refused(tmp_path, cut, f"report {{path}}, line {cut.count(chr(10)) + 1}: the last row "
                            f"is cut short ({cells} of 36 cells): the report is incomplete; "
                            f"{rows} rows where its header says runs: 301")


def test_cut_short_inside_a_row_at_a_cell_boundary(report_text, tmp_path):
    lines = report_text.split("\n")
    h = _header_lines(report_text)
    partial = ",".join(lines[h + 3].split(",")[:5])
    text = "\n".join([*lines[:h + 3], partial])
    _refused(tmp_path, text, f"report {{path}}, line {h + 4}: the last row is cut short "
                             "(5 of 36 cells): the report is incomplete; 3 rows where its "
                             "header says runs: 301")


def test_cut_short_in_the_last_cell(report_text, tmp_path):
    text = report_text[:-2]  # the last rank loses a digit and the line end
    lines = text.split("\n")
    _refused(tmp_path, text, f"report {{path}}, line {len(lines)}: the last row is cut "
                             "short (no line end): the report is incomplete")


def test_cut_short_after_whole_rows(report_text, tmp_path):
    lines = report_text.split("\n")
    h = _header_lines(report_text)
    text = "\n".join(lines[:h + 1 + 10]) + "\n"
    _refused(tmp_path, text, "report {path}: 10 rows where its header says runs: 301: the "
                             "report is incomplete or was edited")


def test_cut_short_in_the_header(report_text, tmp_path):
    _refused(tmp_path, report_text[:60], "report {path}, line 2: malformed header line: the "
             "value of 'problem_options' is not JSON (Unterminated string starting at, "
             "column 13)")


def test_no_rows_where_the_header_says_some(report_text, tmp_path):
    h = _header_lines(report_text)
    text = "\n".join(report_text.split("\n")[:h + 1]) + "\n"
    _refused(tmp_path, text, "report {path}: 0 rows where its header says runs: 301: the "
                             "report is incomplete or was edited")


def test_more_rows_than_the_header_says(report_text, tmp_path):
    text = report_text.replace("# runs: 301\n", "# runs: 300\n")
    _refused(tmp_path, text, "report {path}: 301 rows where its header says runs: 300: the "
                             "report is incomplete or was edited")


@pytest.mark.parametrize("column", ["diverged", "feasible", "cost", "k_ele_i", "rank",
                                    "stage", "run"])
def test_a_blank_required_cell(report_text, tmp_path, column):
    text, line = _replace_cell(report_text, 5, column, "")
    _refused(tmp_path, text, f"report {{path}}, line {line}: blank {column!r} cell")


@pytest.mark.parametrize("value", ["true", "1", "0", "yes", "TRUE", "nan"])
@pytest.mark.parametrize("column", ["diverged", "feasible"])
def test_a_non_boolean_flag(report_text, tmp_path, column, value):
    text, line = _replace_cell(report_text, 7, column, value)
    _refused(tmp_path, text, f"report {{path}}, line {line}: {column!r} must be True or "
                             f"False, got {value!r}")


@pytest.mark.parametrize("column", ["cost", "k_pit_p", "rank"])
def test_a_non_number_where_a_number_belongs(report_text, tmp_path, column):
    text, line = _replace_cell(report_text, 2, column, "1.2.3")
    _refused(tmp_path, text, f"report {{path}}, line {line}: {column!r} must be a number, "
                             "got '1.2.3'")


def test_a_row_with_too_many_cells(report_text, tmp_path):
    lines = report_text.split("\n")
    h = _header_lines(report_text)
    lines[h + 2] += ",7"
    _refused(tmp_path, "\n".join(lines), f"report {{path}}, line {h + 3}: 37 cells where the "
                                         "column line has 36")


def test_a_blank_line_among_the_rows(report_text, tmp_path):
    lines = report_text.split("\n")
    h = _header_lines(report_text)
    lines.insert(h + 2, "")
    _refused(tmp_path, "\n".join(lines), f"report {{path}}, line {h + 3}: blank line (a "
                                         "report has none)")


def test_a_trailing_blank_line(report_text, tmp_path):
    lines = report_text.split("\n")
    _refused(tmp_path, report_text + "\n", f"report {{path}}, line {len(lines)}: blank line "
                                           "(a report has none)")


def test_an_older_version_is_named(report_text, tmp_path):
    text = report_text.replace(f'# udviz_version: "{VERSION}"', '# udviz_version: "0.0.3"')
    text = text.replace(",rank\n", ",place\n", 1)
    h = _header_lines(text)
    _refused(tmp_path, text, f"report {{path}}, line {h + 1}: missing columns 'rank' (a "
                             f"report has stage, run, {', '.join(GAINS)}, cost, diverged, "
                             f"feasible, rank) (written by udviz 0.0.3; this is udviz "
                             f"{VERSION})")


def test_a_report_from_before_udviz_version_says_so_when_refused(report_text, tmp_path):
    text = report_text.replace(f'# udviz_version: "{VERSION}"\n', "")
    text = text.replace("# runs: 301\n", "")
    _refused(tmp_path, text, "report {path}: not a udviz report (its header has no 'runs' "
                             "line) (its header has no udviz_version: written by a udviz "
                             "from before reports recorded their version; this is udviz "
                             f"{VERSION})")


def test_the_current_version_adds_no_note(report_text, tmp_path):
    text, _ = _replace_cell(report_text, 1, "cost", "")
    path = tmp_path / "r.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"blank 'cost' cell$"):
        read_report(path)


def test_whole_number_floats_read_back_as_floats(tmp_path):
    result = ud_search(helicopter_pid(), 11)  # k_ele_p is a whole number in every run
    assert (result.runs["k_ele_p"] % 1 == 0).all()
    text = result.to_csv(tmp_path / "r.csv").read_text()
    assert "\n1,1,6,9,6,9,1,11,30,48,15,48,0,6," in text  # written without a decimal point
    back = read_report(tmp_path / "r.csv")
    pd.testing.assert_frame_equal(back.runs, result.runs, check_exact=True)
    assert "dtypes" not in back.info and back.info == result.info


def test_a_report_without_dtypes_still_reads_gains_and_costs_as_floats(tmp_path):
    result = ud_search(helicopter_pid(), 11)
    path = result.to_csv(tmp_path / "r.csv")
    text = re.sub(r"^# dtypes: .*\n", "", path.read_text(), flags=re.M)
    path.write_text(text)
    back = read_report(path)
    assert all(back.runs[g].dtype == np.float64 for g in [*GAINS, "cost"])
    pd.testing.assert_frame_equal(back.runs[GAINS], result.runs[GAINS], check_exact=True)


@pytest.mark.parametrize(("value", "what"), [
    ('{"nope": "float64"}', "names the column 'nope', which the report does not have"),
    ('{"cost": "str"}', "gives column 'cost' the dtype 'str'; only float64 and int64 are "
                        "written"),
    ('{"cost": "int64"}', "says column 'cost' holds int64 values; it does not"),
    ('{"rank": "int64", "itae_ele": "int64"}',
     "says column 'itae_ele' holds int64 values; it does not"),
    ('["cost"]', "must map columns to numeric dtypes, got ['cost']"),
])
def test_bad_dtypes_in_the_header(report_text, tmp_path, value, what):
    text = re.sub(r"^# dtypes: .*$", f"# dtypes: {value}", report_text, flags=re.M)
    line = _line_of(text, "# dtypes: ")
    _refused(tmp_path, text, f"report {{path}}, line {line}: malformed header: 'dtypes' "
                             f"{what}")


# ---------------------------------------------------------------- bad paths and edited reports


@pytest.mark.parametrize(("path", "got"), [(5, "5 (int)"), (None, "None (NoneType)"),
                                           (3.5, "3.5 (float)")])
def test_read_report_refuses_a_path_that_is_not_a_path(path, got):
    with pytest.raises(ValueError, match=re.escape(
            f"report path must be a str or os.PathLike, got {got}")):
        read_report(path)


def test_read_report_refuses_a_bytes_path():
    with pytest.raises(ValueError, match=re.escape(
            "report path must be a str or os.PathLike of str, got b'r.csv' (bytes)")):
        read_report(b"r.csv")


def test_read_report_refuses_an_empty_path_and_a_nul_byte():
    with pytest.raises(ValueError, match=re.escape("report path is empty; name a file")):
        read_report("")
    with pytest.raises(ValueError, match=re.escape(
            "report path 'r\\x00.csv' contains a NUL byte; name a file")):
        read_report("r\x00.csv")


def test_read_report_refuses_a_fifo_without_reading_it(tmp_path):
    import os

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=re.escape(
            f"report {fifo} is a FIFO; a report is a regular file")):
        read_report(fifo)  # reading it would wait for a writer forever


def test_read_report_refuses_a_device_and_a_link_to_one(tmp_path):
    link = tmp_path / "zero.csv"
    link.symlink_to("/dev/zero")
    for path in ("/dev/zero", link):
        with pytest.raises(ValueError, match=re.escape(
                f"report {path} is a character device; a report is a regular file")):
            read_report(path)  # reading it would never end


def test_read_report_refuses_a_folder(tmp_path):
    with pytest.raises(ValueError, match=re.escape(
            f"report {tmp_path} is a directory; a report is a regular file")):
        read_report(tmp_path)


def test_read_report_of_a_missing_file_is_an_oserror(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_report(tmp_path / "nope.csv")


@pytest.mark.parametrize("dtype", ["float16", "float32", "int8", "uint64", "bool", "object"])
def test_a_dtype_the_writer_never_writes_is_refused(report_text, tmp_path, dtype):
    text = re.sub(r'"cost": "float64"', f'"cost": "{dtype}"', report_text)
    line = _line_of(text, "# dtypes: ")
    _refused(tmp_path, text, f"report {{path}}, line {line}: malformed header: 'dtypes' gives "
                             f"column 'cost' the dtype '{dtype}'; only float64 and int64 are "
                             "written")


@pytest.mark.parametrize("name", ["cost", "run", "stage", "level_x", "cost_worst"])
def test_a_reserved_gain_name_in_the_header_is_refused(report_text, tmp_path, name):
    text = report_text.replace('"k_ele_p", "k_ele_d"', f'"{name}", "k_ele_d"', 1)
    assert text != report_text
    line = _line_of(text, "# gains: ")
    _refused(tmp_path, text, f"report {{path}}, line {line}: malformed header: 'gains' names "
                             f"{name!r}, one of udviz's own column names; reserved are "
                             f"{list(udviz.space.RESERVED_NAMES)} and any name starting with "
                             "'level_'")


@pytest.mark.parametrize(("row", "value"), [(2, "1"), (3, "2"), (1, "0"), (5, "5.0"),
                                            (4, "04")])
def test_run_numbers_must_be_one_to_n_in_order(report_text, tmp_path, row, value):
    text, line = _replace_cell(report_text, row, "run", value)
    _refused(tmp_path, text, f"report {{path}}, line {line}: 'run' must be {row} here (runs "
                             f"are numbered 1 to 301 in order), got {value!r}")


@pytest.mark.parametrize("value", ["0", "-1", "0.5"])
def test_a_stage_below_one_is_refused(report_text, tmp_path, value):
    text, line = _replace_cell(report_text, 3, "stage", value)
    _refused(tmp_path, text, f"report {{path}}, line {line}: 'stage' must be >= 1, got "
                             f"{value!r}")


@pytest.mark.parametrize("value", ["1_000", " 1", "1 ", "1_0.5", " 0.25 "])
@pytest.mark.parametrize("column", ["cost", "k_pit_p", "rank", "stage", "itae_ele"])
def test_numbers_with_underscores_or_spaces_are_refused(report_text, tmp_path, column,
                                                        value):
    text, line = _replace_cell(report_text, 2, column, value)
    _refused(tmp_path, text, f"report {{path}}, line {line}: {column!r} must be a number as "
                             f"reports write them (no '_', no spaces around it), got "
                             f"{value!r}")


# ------------------------------------------------- one dtype rule for writer and reader


def _space():
    from udviz.space import ParameterSpace

    return ParameterSpace.from_ranges({"a": (0.0, 1.0), "b": (-1.0, 1.0)})


def test_float32_and_int32_metrics_of_a_vectorized_function_round_trip(tmp_path):
    from udviz.problems import Problem

    def func(K):
        return {"cost": (K[:, 0] ** 2 + K[:, 1] ** 2).astype(np.float32),
                "spread": np.abs(K[:, 0] - K[:, 1]).astype(np.float32),
                "count": np.arange(len(K), dtype=np.int32)}

    problem = Problem.from_function(func, _space(), vectorized=True)
    frame = problem.evaluate([[0.5, 0.5], [0.25, -1.0]])
    assert [str(frame[c].dtype) for c in ("cost", "spread", "count")] == ["float64"] * 3
    assert frame["spread"].tolist() == [0.0, 1.25] and frame["count"].tolist() == [0.0, 1.0]
    result = ud_search(problem, 7)
    path = result.to_csv(tmp_path / "r.csv")  # float32/int32 in the header were refused
    back = read_report(path)
    pd.testing.assert_frame_equal(back.runs, result.runs, check_exact=True)


def test_to_csv_writes_float64_and_int64_for_narrower_columns(tmp_path):
    runs = pd.DataFrame({"stage": np.array([1, 1], dtype=np.int32), "run": [1, 2],
                         "a": np.array([0.1, 0.7], dtype=np.float32), "b": [0.0, 1.0],
                         "cost": np.array([2.5, np.inf], dtype=np.float32),
                         "diverged": [False, True], "feasible": [True, False],
                         "small": np.array([3, -4], dtype=np.int8),
                         "rank": np.array([1, 2], dtype=np.uint16)})
    path = SearchResult(runs, ["a", "b"]).to_csv(tmp_path / "r.csv")
    line = next(x for x in path.read_text().split("\n") if x.startswith("# dtypes: "))
    assert line == ('# dtypes: {"stage": "int64", "run": "int64", "a": "float64", "b": '
                    '"float64", "cost": "float64", "small": "int64", "rank": "int64"}')
    back = read_report(path)
    assert {str(t) for c, t in back.runs.dtypes.items()
            if c not in ("diverged", "feasible")} == {"float64", "int64"}
    assert back.runs["a"].tolist() == [float(np.float32(0.1)), float(np.float32(0.7))]
    assert back.runs["cost"].tolist() == [2.5, math.inf]
    assert back.runs["small"].tolist() == [3, -4] and back.runs["rank"].tolist() == [1, 2]
    assert back.runs["stage"].dtype == np.int64 and back.runs["small"].dtype == np.int64


# ------------------------------------------------- runs and udviz_version always written


def _header(path) -> dict[str, str]:
    return dict(line[2:].split(": ", 1) for line in path.read_text().split("\n")
                if line.startswith("# "))


def test_a_trimmed_result_reads_back(tmp_path):
    r = ud_search(helicopter_pid(), 11)
    trimmed = SearchResult(r.runs.head(1), r.gains, r.timings, r.info)
    path = trimmed.to_csv(tmp_path / "r.csv")  # its header said runs: 11 and was refused
    assert _header(path)["runs"] == "1"
    back = read_report(path)
    pd.testing.assert_frame_equal(back.runs, trimmed.runs, check_exact=True)
    assert back.info == {**r.info, "runs": 1}


def test_a_result_built_by_hand_reads_back_with_this_version(tmp_path):
    runs = pd.DataFrame({"stage": [1, 1], "run": [1, 2], "a": [0.5, 0.25], "b": [0.0, 1.0],
                         "cost": [0.25, 1.0625], "diverged": [False, False],
                         "feasible": [True, True], "rank": [1, 2]})
    for info in ({}, {"runs": 7, "udviz_version": "0.0.1", "method": "mine"}):
        path = SearchResult(runs, ["a", "b"], {}, info).to_csv(tmp_path / "r.csv")
        header = _header(path)
        assert header["runs"] == "2" and header["udviz_version"] == f'"{VERSION}"'
        back = read_report(path)
        pd.testing.assert_frame_equal(back.runs, runs, check_exact=True)
        assert back.info == {**info, "runs": 2, "udviz_version": VERSION}
