"""Who is at the other end of a live recording: checks made before anything is streamed.

A viewer or proxy speaks gRPC over HTTP/2: :func:`grpc_answers` sends the HTTP/2 client preface
(over TLS for ``rerun+https``, after a handshake that must finish within the time too) and waits
(at most ``timeout`` s, in short steps that answer Ctrl-C) for the server's SETTINGS frame, so a
listener that accepts TCP and never speaks (which would hang the recording's flush for good) or
speaks another protocol is refused before the run. :func:`listener_uid` reads which
user owns a loopback listening socket (``/proc/net/tcp``), so that ``viewer=True`` reuses a
viewer only if it is this user's; :func:`free_port` gives a loopback port for a new viewer.
"""

from __future__ import annotations

import socket
import ssl
import time

PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"  # RFC 9113, 3.4
SETTINGS = bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])  # an empty SETTINGS frame (type 4, stream 0)


def grpc_answers(host: str, port: int, timeout: float, *, tls: bool = False) -> str | None:
    """``None`` if an HTTP/2 (gRPC) server answers at ``host:port`` within ``timeout`` [s]
    (over TLS, its certificate verified, if ``tls``), else why not, in a few words."""
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, port), timeout=timeout) as plain:
            sock = plain
            if tls:
                why, sock = _tls(plain, host, deadline)
                if why is not None:
                    return why
            sock.sendall(PREFACE + SETTINGS)
            got = b""
            while len(got) < 9:
                if time.monotonic() > deadline:
                    return f"it accepted the connection but sent nothing within {timeout:g} s"
                sock.settimeout(0.2)
                try:
                    chunk = sock.recv(9 - len(got))
                except TimeoutError:
                    continue
                if not chunk:
                    return "it closed the connection without an HTTP/2 answer"
                got += chunk
    except OSError as e:
        return f"nothing is listening there ({e.strerror or e})"
    if got[3] != 4:  # the server's first frame must be its SETTINGS
        return f"it does not speak gRPC (HTTP/2): it answered {got!r}"
    return None


def _tls(sock: socket.socket, host: str, deadline: float):
    """``(None, the TLS socket)`` once a TLS handshake (ALPN ``h2``) with ``host`` finished
    before ``deadline``, else ``(why not, None)``."""
    context = ssl.create_default_context()
    context.set_alpn_protocols(["h2"])
    sock.settimeout(max(deadline - time.monotonic(), 0.01))
    try:
        wrapped = context.wrap_socket(sock, server_hostname=host)
    except TimeoutError:
        return "it accepted the connection but did not complete a TLS handshake in time", None
    except ssl.SSLCertVerificationError as e:
        return f"its TLS certificate was refused ({e.verify_message})", None
    except (ssl.SSLError, ConnectionError) as e:
        return f"the TLS handshake failed ({getattr(e, 'reason', None) or e})", None
    return None, wrapped


def listener_uid(port: int) -> int | None:
    """The user id owning the socket that listens on ``127.0.0.1:port`` (or on every IPv4
    interface), from ``/proc/net/tcp``; ``None`` if there is none or it cannot be read."""
    wanted = {f"0100007F:{port:04X}", f"00000000:{port:04X}"}
    try:
        with open("/proc/net/tcp") as f:
            next(f)
            for line in f:
                fields = line.split()
                if len(fields) > 7 and fields[1] in wanted and fields[3] == "0A":  # LISTEN
                    return int(fields[7])
    except (OSError, ValueError, StopIteration):
        return None
    return None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
