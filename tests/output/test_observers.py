"""``mjswarm run`` never loses a finished run to an observer, and its peers and files are safe:
the trajectory and summary are written before the recording closes and before the figures and
the video, each failing observer is one line (exit 2); the recording replaces a good one only
when complete; a peer must speak gRPC; a full disk is one line naming the path."""

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mjswarm.output.recording import peers, sinks
from mjswarm.sim.trajectory import Trajectory

MJSWARM = [sys.executable, "-m", "mjswarm"]
SHORT = ["--set", "duration=2", "--quiet"]


def mjswarm(cwd, *args, env=None, timeout=600, preexec_fn=None):
    env = {**os.environ, "MUJOCO_GL": "egl", **(env or {})}
    return subprocess.run([*MJSWARM, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=preexec_fn)  # fmt: skip


def error_lines(result) -> list[str]:
    """The ``mjswarm: error:`` lines (no traceback anywhere)."""
    assert "Traceback" not in result.stderr, result.stderr
    return [x for x in result.stderr.splitlines() if x.startswith("mjswarm: error:")]


def one_error(result, *names) -> str:
    lines = error_lines(result)
    assert len(lines) == 1, result.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def assert_run_saved(folder: Path) -> None:
    assert (folder / "summary.json").is_file() and (folder / "trajectory.npz").is_file()
    assert len(Trajectory.load(str(folder / "trajectory.npz"))[0]) > 1


def fill(folder: Path, leave: int = 0) -> None:
    st = os.statvfs(folder)
    (folder / "filler").write_bytes(bytes(max(st.f_bavail * st.f_frsize - leave, 0)))


# --- the recording -------------------------------------------------------------------------------


def test_a_full_disk_under_the_recording_loses_no_run(tmp_path, tmpfs):
    result = mjswarm(tmp_path, "run", "--set", "duration=40", "--quiet", "--rrd",
                     str(tmpfs / "r.rrd"), "--out", "o")  # fmt: skip
    assert result.returncode == 2
    one_error(result, "--rrd", str(tmpfs / "r.rrd"), "No space left on device")
    assert_run_saved(tmp_path / "o")
    assert "scenario paper" in result.stdout  # the summary is printed too
    assert sorted(p.name for p in tmpfs.iterdir()) == []  # no truncated recording


def test_a_failed_run_never_replaces_a_good_recording(tmp_path):
    good = mjswarm(tmp_path, "run", *SHORT, "--rrd", "r.rrd")
    assert good.returncode == 0, good.stderr
    before = (tmp_path / "r.rrd").read_bytes()
    diverging = ["--set", "plant.max_force=1e12", "--set", "plant.speed_limit=false", "--set",
                 "controller.kp=1e4", "--set", "timestep=0.01", "--set", "duration=10"]  # fmt: skip
    bad = mjswarm(tmp_path, "run", *diverging, "--quiet", "--rrd", "r.rrd")
    assert bad.returncode == 1
    assert (tmp_path / "r.rrd").read_bytes() == before
    assert (tmp_path / "r_partial.rrd").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd", "r_partial.rrd"]


@pytest.fixture
def silent_listener():
    server = socket.create_server(("127.0.0.1", 0))
    conns, stop = [], threading.Event()

    def serve():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(server.accept()[0])
            except TimeoutError:
                continue

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join()
    for c in conns:
        c.close()
    server.close()


def test_connect_to_a_listener_that_never_speaks_is_refused_before_the_run(
    tmp_path, silent_listener
):
    url = f"rerun+http://127.0.0.1:{silent_listener}/proxy"
    result = mjswarm(tmp_path, "run", "--set", "duration=2", "--connect", url, timeout=120)
    assert result.returncode == 2
    one_error(result, f"no rerun viewer at {url}", "sent nothing within 2 s")
    assert result.stderr.count("\n") == 1  # no progress line: the run never started


def test_the_grpc_probe_tells_a_silent_listener_and_an_http_server(silent_listener):
    assert "sent nothing within 0.5 s" in peers.grpc_answers("127.0.0.1", silent_listener, 0.5)
    import http.server

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        why = peers.grpc_answers("127.0.0.1", server.server_address[1], 2.0)
    finally:
        server.shutdown()
        server.server_close()
    assert why is not None and "gRPC" in why


@pytest.fixture
def proxy():
    """``rerun --serve-grpc`` on a free loopback port: ``(port, process)``."""
    port = peers.free_port()
    cmd = [sinks._rerun_executable(), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)]
    env = {**os.environ, "RUST_LOG": "off"}
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=env)  # fmt: skip
    deadline = time.monotonic() + 60
    while peers.grpc_answers("127.0.0.1", port, 0.5) is not None:
        assert proc.poll() is None and time.monotonic() < deadline, "the proxy did not start"
        time.sleep(0.1)
    yield port, proc
    if proc.poll() is None:
        proc.terminate()
    proc.wait(timeout=30)


def test_the_probe_accepts_a_rerun_proxy(proxy):
    assert peers.grpc_answers("127.0.0.1", proxy[0], 5.0) is None


@pytest.mark.parametrize("scheme", ["rerun+https", "rerun"])  # rerun:// is rerun+https://
def test_a_wrong_scheme_is_refused_before_the_run(tmp_path, proxy, scheme):
    url = f"{scheme}://127.0.0.1:{proxy[0]}/proxy"  # TLS to a cleartext proxy
    result = mjswarm(tmp_path, "run", *SHORT, "--connect", url, "--out", "o")
    assert result.returncode == 2
    one_error(result, f"no rerun viewer at {url}", "TLS handshake failed")
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").iterdir())


def test_a_silent_tls_peer_is_refused_within_the_timeout(tmp_path, silent_listener):
    """``rerun+https``: the TLS handshake itself has to finish in time (a listener that
    accepts and never speaks hung the recording's flush for good)."""
    why = peers.grpc_answers("127.0.0.1", silent_listener, 0.5, tls=True)
    assert why is not None and "did not complete a TLS handshake" in why
    url = f"rerun+https://127.0.0.1:{silent_listener}/proxy"
    result = mjswarm(tmp_path, "run", "--set", "duration=2", "--connect", url, timeout=120)
    assert result.returncode == 2
    one_error(result, f"no rerun viewer at {url}", "TLS handshake")


def test_a_tls_peer_with_an_untrusted_certificate_is_refused():
    """A TLS server whose certificate no trusted authority signed (self-signed, in
    ``tests/output/data``, valid until 2126) is refused by name, never streamed to."""
    import ssl

    data = Path(__file__).parent / "data"
    key, cert = data / "untrusted-key.pem", data / "untrusted-cert.pem"
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    context.load_cert_chain(cert, key)
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def serve():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn = server.accept()[0]
            except TimeoutError:
                continue
            try:
                context.wrap_socket(conn, server_side=True).close()
            except (ssl.SSLError, OSError):
                conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        why = peers.grpc_answers("127.0.0.1", server.getsockname()[1], 5.0, tls=True)
    finally:
        stop.set()
        thread.join()
        server.close()
    assert why is not None and "certificate was refused" in why


def test_a_viewer_closed_mid_run_loses_no_run(tmp_path, proxy):
    port, proc = proxy
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    command = [*MJSWARM, "run", "swarm100", "--set", "duration=40", "--connect", url,
               "--out", "o"]  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": "egl"}
    child = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, text=True,
                             stderr=subprocess.PIPE, env=env)  # fmt: skip
    err = []
    for line in child.stderr:  # the first progress line: data is flowing to the proxy
        err.append(line)
        if line.startswith("run swarm100"):
            break
    proc.send_signal(signal.SIGKILL)  # the viewer goes away
    out, rest = child.communicate(timeout=600)
    err = "".join(err) + rest
    assert "Traceback" not in err
    assert_run_saved(tmp_path / "o")
    assert "scenario swarm100" in out
    if child.returncode:  # the data may all have gone out before the kill
        assert child.returncode == 2
        lines = [x for x in err.splitlines() if x.startswith("mjswarm: error:")]
        assert len(lines) == 1 and "recording not fully delivered" in lines[0], err


def test_viewer_reuses_only_this_users_viewer(monkeypatch):
    """Port 9876 held by another user's listener: a viewer of our own on a free port."""
    started = []

    class FakeViewer:
        def __init__(self, cmd, **kwargs):
            started.append(cmd)

        def poll(self):
            return None

    monkeypatch.setattr(sinks, "_listening", lambda host, port, timeout: True)
    monkeypatch.setattr(sinks, "listener_uid", lambda port: 0 if port == 9876 else os.getuid())
    monkeypatch.setattr(os, "getuid", lambda: 4242)
    monkeypatch.setattr(sinks, "free_port", lambda: 45678)
    monkeypatch.setattr(sinks, "_rerun_executable", lambda: "rerun")
    monkeypatch.setattr(sinks.subprocess, "Popen", FakeViewer)
    assert sinks._start_viewer() == "rerun+http://127.0.0.1:45678/proxy"
    assert started == [["rerun", "--bind", "127.0.0.1", "--port", "45678", "--expect-data-soon"]]


def test_listener_uid_reads_the_owner_of_a_loopback_listener():
    with socket.create_server(("127.0.0.1", 0)) as server:
        assert peers.listener_uid(server.getsockname()[1]) == os.getuid()


def test_view_hands_rerun_the_file_as_a_file(tmp_path, monkeypatch):
    (tmp_path / "--help").write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    calls = []
    monkeypatch.setattr(sinks, "_no_display_reason", lambda: None)
    monkeypatch.setattr(sinks, "_rerun_executable", lambda: "rerun")
    monkeypatch.setattr(sinks.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    from mjswarm.cli import main

    assert main(["view", "--", "--help"]) == 0
    assert calls == [["rerun", "--bind", "127.0.0.1", str(tmp_path / "--help")]]


# --- files ---------------------------------------------------------------------------------------


def test_a_planted_link_at_the_old_temporary_name_is_never_followed(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "summary.partial.json").symlink_to(victim)
    (tmp_path / "out" / "trajectory.partial.npz").symlink_to(victim)
    result = mjswarm(tmp_path, "run", *SHORT, "--out", "out")
    assert result.returncode == 0, result.stderr
    assert victim.read_text() == "precious"
    assert_run_saved(tmp_path / "out")


def test_two_runs_writing_one_folder_at_once(tmp_path):
    command = [*MJSWARM, "run", "--set", "duration=30", "--quiet", "--out", "o"]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    for _ in range(3):
        procs = [subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True) for _ in range(2)]  # fmt: skip
        for p in procs:
            _, err = p.communicate(timeout=600)
            assert p.returncode == 0 and "Traceback" not in err, err
        assert_run_saved(tmp_path / "o")
        assert not [p for p in (tmp_path / "o").iterdir() if "partial" in p.name]


@pytest.mark.parametrize("option", ["--out", "--figures"])
def test_a_full_disk_for_an_output_folder_is_one_line_before_the_run(tmp_path, tmpfs, option):
    fill(tmpfs)
    result = mjswarm(tmp_path, "run", "--set", "duration=2", option, str(tmpfs / "o"))
    assert result.returncode == 2
    one_error(result, option, str(tmpfs / "o"), "No space left on device")
    assert result.stderr.count("\n") == 1  # no progress line: refused before the run


@pytest.mark.render
def test_a_full_tmpdir_fails_the_video_alone(tmp_path, tmpfs):
    """TMPDIR with 16 kB left (Python's tempfile skips a folder that takes no file at all):
    the helpers' pickled frame maker does not fit."""
    fill(tmpfs, leave=16384)
    result = mjswarm(tmp_path, "run", "--set", "duration=8", "--quiet", "--out", "o", "--video",
                     "v.mp4", "--workers", "2", env={"TMPDIR": str(tmpfs)})  # fmt: skip
    assert result.returncode == 2
    one_error(result, "--video", "TMPDIR", "No space left on device")
    assert_run_saved(tmp_path / "o")
    assert not (tmp_path / "v.mp4").exists()
    assert sorted(p.name for p in tmpfs.iterdir()) == ["filler"]


# --- memory --------------------------------------------------------------------------------------


def test_the_memory_check_honours_the_address_space_limit(tmp_path):
    """Under ``ulimit -v 3000000`` (3 GB), a run that needs more is refused before the first
    step, naming the limit; the free memory here may be much larger."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3_000_000 * 1024, resource.RLIM_INFINITY))

    result = mjswarm(tmp_path, "run", "swarm12", "--set", "duration=20000", "--record-every",
                     "1", preexec_fn=limit, timeout=300)  # fmt: skip
    assert result.returncode == 2
    line = one_error(result, "record_every = 1 keeps 20000001 samples of 12 robots",
                     "RLIMIT_AS, ulimit -v", "--record-every")  # fmt: skip
    assert result.stderr.count("\n") == 1, line  # no progress line
