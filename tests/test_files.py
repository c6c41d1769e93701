"""Writing replaces only what it should: the shared writer behind every file udviz writes."""

from __future__ import annotations

import os
import re
import select
import stat
import threading
from pathlib import Path

import pytest

from udviz._files import check_writable, write_text
from udviz.cli import main
from udviz.search import read_report

SEARCH = ["search", "helicopter", "--n", "13", "--quiet"]
SCENE = ["scene", "helicopter", "--gains", "10,10,5,10,10,1", "--horizon", "1"]


def _mode(path: Path) -> int:
    return stat.S_IMODE(os.lstat(path).st_mode)


def _read_fifo(path: Path) -> tuple[threading.Thread, list[bytes]]:
    """Start a thread that reads ``path`` (a FIFO) to its end; its bytes land in the list.

    The read end is opened before this returns (non-blocking, so without a writer), so a
    writer that refuses a FIFO with no reader finds one; the thread then waits for data
    and reads until the writer closes it.
    """
    got: list[bytes] = []
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)

    def read() -> None:
        chunks = []
        poller = select.poll()
        poller.register(fd, select.POLLIN)
        try:
            while poller.poll(20_000):  # no hang-up is reported before a first writer
                chunk = os.read(fd, 1 << 16)
                if not chunk:
                    break
                chunks.append(chunk)
        finally:
            os.close(fd)
        got.append(b"".join(chunks))

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread, got


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_a_new_file_gets_the_mode_of_any_new_file(tmp_path):
    old = os.umask(0o027)
    try:
        path = write_text(tmp_path / "r.csv", "a,b\n1,2\n")
    finally:
        os.umask(old)
    assert path == tmp_path / "r.csv"
    assert path.read_bytes() == b"a,b\n1,2\n"
    assert _mode(path) == 0o640  # 0o666 less the umask 0o027
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]  # no temporary file left


def test_an_existing_file_keeps_its_mode(tmp_path, umask_022):
    path = tmp_path / "r.csv"
    path.write_text("old\n")
    path.chmod(0o640)
    inode = path.stat().st_ino
    write_text(path, "new\r\nline\n")
    assert path.read_bytes() == b"new\r\nline\n"  # written as given, no translation
    assert _mode(path) == 0o640  # not the umask's 0o644
    assert path.stat().st_ino != inode  # replaced whole, not rewritten in place


def test_a_symlink_stays_a_link_and_its_target_is_written(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "links").mkdir()
    target = tmp_path / "data" / "report.csv"
    target.write_text("old\n")
    target.chmod(0o600)
    link = tmp_path / "links" / "latest.csv"
    link.symlink_to(Path("..") / "data" / "report.csv")
    assert write_text(link, "new\n") == link
    assert link.is_symlink() and os.readlink(link) == os.path.join("..", "data", "report.csv")
    assert target.read_text() == "new\n" and _mode(target) == 0o600
    assert [p.name for p in (tmp_path / "data").iterdir()] == ["report.csv"]
    assert [p.name for p in (tmp_path / "links").iterdir()] == ["latest.csv"]


def test_a_dangling_symlink_gets_its_target_created(tmp_path):
    link = tmp_path / "link.csv"
    link.symlink_to("made.csv")
    write_text(link, "x\n")
    assert link.is_symlink() and (tmp_path / "made.csv").read_text() == "x\n"


def test_a_symlink_loop_is_refused(tmp_path):
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    with pytest.raises(ValueError, match=re.escape(f"report {tmp_path / 'a'} is a symlink "
                                                   "loop")):
        write_text(tmp_path / "a", "x", what="report")


def test_a_fifo_is_written_in_place_and_stays_a_fifo(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo, 0o600)
    thread, got = _read_fifo(fifo)
    write_text(fifo, "through the pipe\n")
    thread.join(10)
    assert got == [b"through the pipe\n"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and _mode(fifo) == 0o600
    assert [p.name for p in tmp_path.iterdir()] == ["pipe"]


def test_a_fifo_with_no_reader_is_refused_at_once(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo, 0o600)
    with pytest.raises(ValueError, match=re.escape(
            f"report {fifo} is a FIFO with no reader; start a reader or name a file")):
        write_text(fifo, "nobody listens\n", what="report")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert [p.name for p in tmp_path.iterdir()] == ["pipe"]


def test_a_search_result_to_a_fifo_with_no_reader_is_refused(tmp_path):
    from udviz import helicopter_pid
    from udviz.search import ud_search

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    result = ud_search(helicopter_pid(horizon=0.2), 7)
    with pytest.raises(ValueError, match=re.escape(f"{fifo} is a FIFO with no reader")):
        result.to_csv(fifo)


def test_a_path_with_a_nul_byte_is_refused_naming_it(tmp_path):
    path = str(tmp_path / "r\x00.csv")
    message = f"report path {path!r} contains a NUL byte; name a file"
    for call in (lambda: write_text(path, "x\n", what="report"),
                 lambda: check_writable(path, what="report")):
        with pytest.raises(ValueError, match=re.escape(message)):
            call()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("mode", [0o555, 0o500, 0o111])
def test_a_file_in_a_folder_without_a_write_bit_is_refused_even_for_root(tmp_path, mode):
    folder = tmp_path / "ro"
    folder.mkdir()
    old = folder / "r.csv"
    old.write_text("keep me\n")
    folder.chmod(mode)
    try:
        message = (f"report {{}}: folder {folder} is read-only (mode {mode:04o}); make it "
                   "writable or choose another folder")
        for path in (old, folder / "new.csv"):
            for call in (lambda p=path: write_text(p, "new\n", what="report"),
                         lambda p=path: check_writable(p, what="report")):
                with pytest.raises(ValueError, match=re.escape(message.format(path))):
                    call()
    finally:
        folder.chmod(0o755)
    assert old.read_text() == "keep me\n"
    assert [p.name for p in folder.iterdir()] == ["r.csv"]


def test_cli_csv_in_a_read_only_folder_is_refused_up_front(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        assert main([*SEARCH, "--csv", str(folder / "r.csv")]) == 2
        _one_line_error(capsys, f"udviz: error: --csv {folder / 'r.csv'}: folder {folder} "
                        "is read-only (mode 0555)")
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


def test_a_device_node_is_written_in_place(tmp_path):
    node = tmp_path / "null"
    try:
        os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a /dev/null of our own
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc}); the FIFO test covers it")
    write_text(node, "into the void\n")
    st = os.lstat(node)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == os.makedev(1, 3)
    assert [p.name for p in tmp_path.iterdir()] == ["null"]


@pytest.mark.parametrize("mode", [0o444, 0o400, 0o000, 0o555])
def test_a_file_without_a_write_bit_is_refused_even_for_root(tmp_path, mode):
    path = tmp_path / "r.csv"
    path.write_text("keep me\n")
    path.chmod(mode)
    message = f"report {path} is read-only (mode {mode:04o}); make it writable or choose"
    for call in (lambda: write_text(path, "new\n", what="report"),
                 lambda: check_writable(path, what="report")):
        with pytest.raises(ValueError, match=re.escape(message)):
            call()
    path.chmod(0o644)  # to read it back whoever runs the tests
    assert path.read_text() == "keep me\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


def test_a_link_to_a_read_only_file_is_refused_naming_both(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("keep\n")
    target.chmod(0o444)
    link = tmp_path / "l.csv"
    link.symlink_to(target)
    with pytest.raises(ValueError, match=re.escape(f"{link} (a link to {target}) is "
                                                   "read-only (mode 0444)")):
        write_text(link, "new\n")
    assert target.read_text() == "keep\n"


def test_unrelated_files_beside_it_are_never_touched(tmp_path):
    bystanders = {"r.csv.part": "mine\n", "r.csv.tmp": "mine too\n",
                  ".r.csv.tmp": "and this\n", "r.csv~": "backup\n"}
    for name, text in bystanders.items():
        (tmp_path / name).write_text(text)
    write_text(tmp_path / "r.csv", "report\n")
    write_text(tmp_path / "r.csv", "again\n")
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == {
        **bystanders, "r.csv": "again\n"}


def test_a_failure_leaves_the_old_file_and_nothing_else(tmp_path, monkeypatch):
    path = tmp_path / "r.csv"
    path.write_text("old\n")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_text(path, "new\n")
    with pytest.raises(OSError, match="disk full"):
        write_text(tmp_path / "new.csv", "new\n")
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == {"r.csv": "old\n"}


def test_an_unencodable_text_touches_nothing(tmp_path):
    with pytest.raises(UnicodeEncodeError):
        write_text(tmp_path / "r.csv", "gain \u00e9", encoding="ascii")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("name", "message"), [
    ("", "report path is empty; name a file"),
    (".", "report . is a directory; name a file"),
    ("{tmp}", "report {tmp} is a directory; name a file"),
    ("{tmp}/new/", "report {tmp}/new/ ends with '/': it names a folder; name a file"),
    ("{tmp}/no/such/r.csv", "report {tmp}/no/such/r.csv: folder {tmp}/no/such does not exist"),
    ("{tmp}/file.txt/r.csv", "report {tmp}/file.txt/r.csv: {tmp}/file.txt is not a folder"),
])
def test_bad_paths_are_refused(tmp_path, name, message):
    (tmp_path / "file.txt").write_text("x")
    path = name.format(tmp=tmp_path)
    with pytest.raises(ValueError, match="^" + re.escape(message.format(tmp=tmp_path)) + "$"):
        write_text(path, "x", what="report")
    assert [p.name for p in tmp_path.iterdir()] == ["file.txt"]


def test_bad_arguments_are_refused(tmp_path):
    message = "report path must be a str or os.PathLike, got 3 (int)"
    with pytest.raises(ValueError, match=re.escape(message)):
        write_text(3, "x", what="report")
    with pytest.raises(ValueError, match="report text must be a str, got bytes"):
        write_text(tmp_path / "r.csv", b"x", what="report")


def test_a_socket_is_refused(tmp_path):
    import socket

    path = tmp_path / "s"
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(path))
        with pytest.raises(ValueError, match=re.escape(f"report {path} is a socket")):
            write_text(path, "x", what="report")


def test_to_csv_uses_the_writer(tmp_path):
    from udviz import helicopter_pid
    from udviz.search import ud_search

    result = ud_search(helicopter_pid(), 7)
    with pytest.raises(ValueError, match=r"^report path is empty; name a file$"):
        result.to_csv("")
    target = tmp_path / "t.csv"
    (tmp_path / "l.csv").symlink_to("t.csv")
    (tmp_path / "l.csv.part").write_text("bystander\n")
    assert result.to_csv(tmp_path / "l.csv") == tmp_path / "l.csv"
    assert (tmp_path / "l.csv").is_symlink() and len(read_report(target).runs) == 7
    assert (tmp_path / "l.csv.part").read_text() == "bystander\n"


# --- the command line -------------------------------------------------------------------


def _one_line_error(capsys, *parts: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for part in parts:
        assert part in err, err
    return err


def test_cli_csv_to_a_read_only_file_is_refused_up_front(tmp_path, capsys):
    path = tmp_path / "r.csv"
    path.write_text("keep me\n")
    path.chmod(0o444)
    assert main([*SEARCH, "--csv", str(path)]) == 2
    _one_line_error(capsys, f"udviz: error: --csv {path} is read-only (mode 0444)")
    assert path.read_text() == "keep me\n" and _mode(path) == 0o444


@pytest.mark.parametrize(("name", "message"), [
    ("", "argument --csv: must name a file, got ''"), (".", "--csv . is a directory")])
def test_cli_csv_to_a_folder_is_refused(tmp_path, capsys, monkeypatch, name, message):
    monkeypatch.chdir(tmp_path)
    assert main([*SEARCH, "--csv", name]) == 2
    _one_line_error(capsys, message)
    assert list(tmp_path.iterdir()) == []


def test_cli_csv_through_a_symlink_keeps_the_link(tmp_path, capsys, umask_022):
    target = tmp_path / "target.csv"
    target.write_text("old\n")
    target.chmod(0o640)
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    assert main([*SEARCH, "--csv", str(link)]) == 0
    assert f"report written to {link}" in capsys.readouterr().out
    assert link.is_symlink() and _mode(target) == 0o640
    assert len(read_report(target).runs) == 13
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "target.csv"]


def test_cli_csv_to_a_fifo_writes_through_it(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    thread, got = _read_fifo(fifo)
    assert main([*SEARCH, "--csv", str(fifo)]) == 0
    thread.join(10)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    copy = tmp_path / "copy.csv"
    copy.write_bytes(got[0])
    assert len(read_report(copy).runs) == 13


def test_cli_html_keeps_an_unrelated_part_file_and_the_mode(tmp_path, capsys, umask_022):
    html = tmp_path / "replay.html"
    html.write_text("old\n")
    html.chmod(0o640)
    part = tmp_path / "replay.html.part"
    part.write_text("someone else's\n")
    assert main([*SCENE, "--html", str(html)]) == 0
    assert f"3D replay written to {html}" in capsys.readouterr().out
    assert html.read_text().startswith("<!doctype html>") and _mode(html) == 0o640
    assert part.read_text() == "someone else's\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay.html", "replay.html.part"]


def test_cli_html_to_a_read_only_file_or_a_folder_is_refused(tmp_path, capsys):
    html = tmp_path / "replay.html"
    html.write_text("keep\n")
    html.chmod(0o444)
    assert main([*SCENE, "--html", str(html)]) == 2
    _one_line_error(capsys, f"--html {html} is read-only (mode 0444)")
    assert html.read_text() == "keep\n"
    assert main([*SCENE, "--html", str(tmp_path)]) == 2
    _one_line_error(capsys, f"--html {tmp_path} is a directory")


def test_to_html_checks_the_path_before_drawing(tmp_path, monkeypatch):
    import numpy as np
    import viser

    from udviz import helicopter_pid
    from udviz.viz import Replay

    gains = np.array([[10, 10, 5, 10, 10, 1.0]])
    replay = Replay.from_problem(helicopter_pid(horizon=1.0), gains, ["given"])

    def no_server(*args, **kwargs):
        raise AssertionError("the replay was drawn before the path was checked")

    monkeypatch.setattr(viser, "ViserServer", no_server)
    with pytest.raises(ValueError, match=r"^HTML replay path is empty; name a file$"):
        replay.to_html("")
    with pytest.raises(ValueError, match=re.escape(f"HTML replay {tmp_path}/no/r.html: "
                                                   f"folder {tmp_path}/no does not exist")):
        replay.to_html(tmp_path / "no" / "r.html")


@pytest.mark.skipif(os.geteuid() != 0, reason="only root may give a file to another user")
def test_root_keeps_the_owner_of_a_file_it_replaces(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("old\n")
    os.chown(path, 4321, 4322)
    path.chmod(0o664)
    write_text(path, "new\n")
    st = path.stat()
    assert (st.st_uid, st.st_gid, _mode(path)) == (4321, 4322, 0o664)
    assert path.read_text() == "new\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write any file with a write bit")
def test_a_file_of_another_user_is_refused(tmp_path):
    path = Path("/etc/hostname") if Path("/etc/hostname").exists() else Path("/etc/passwd")
    if os.access(path, os.W_OK):
        pytest.skip(f"{path} is writable here")
    with pytest.raises(ValueError, match=re.escape(f"{path} is not writable by this user")):
        check_writable(path)
