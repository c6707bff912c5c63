"""CurveZMQ on the robot link: who may publish states, send joint commands, send velocity
commands (docs/hardware_protocol.md, "Security").

Each party has a certificate (a key pair made by ``smartgait-keys``): the robot, the
controller, and each teleop. The side that binds a socket is its CurveZMQ server and
checks every client's public key against an allow-list (a ZAP handler, AllowList); the
side that connects knows the server's public key, so it talks to the real server only:

- state stream: the robot serves it; only the controller's key may subscribe, and the
  controller takes states only from the robot's key (CurveZMQ authenticates the server).
- joint commands: the robot serves it; only the controller's key may send.
- velocity commands: the controller serves it; only the teleops' keys may send.

Every message is encrypted and authenticated, so nothing on the network can forge,
change or replay one into a connection. Without keys (``hardware.keys`` empty) the link
runs in the clear, which the scenario allows on loopback endpoints only.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
import threading
from pathlib import Path

import zmq
import zmq.auth
from zmq.utils import z85

from smartgait.scenario import HardwareConfig, ScenarioError
from smartgait.scenario.validation import read_certificate

ZAP_DOMAIN = b"smartgait"
"""The ZAP domain of every socket this package serves with CurveZMQ."""
ZAP_ENDPOINT = "inproc://zeromq.zap.01"
"""Where libzmq asks a context's ZAP handler (RFC 27)."""
ZAP_POLL_MS = 100
"""How often the handler's thread looks whether it should stop [ms]."""
ROLES = ("robot", "controller", "teleop")
"""The certificates ``smartgait-keys`` makes by default."""
KEY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
"""A certificate's name: a file name in the keys directory, nothing else."""


@dataclasses.dataclass(frozen=True)
class Certificate:
    """A party's CurveZMQ keys (Z85 text, as in the certificate files)."""

    public: bytes
    secret: bytes | None
    """None when the file is the public certificate only."""
    path: str
    field: str
    """The scenario field that named the file (for error messages)."""

    def require_secret(self, who: str) -> bytes:
        if self.secret is None:
            raise ScenarioError(
                f"{self.field} = {self.path!r} is a public certificate: {who} needs the "
                f"secret one ({self.path}_secret, made with it by smartgait-keys)"
            )
        return self.secret


def load_certificate(path: str, field: str) -> Certificate:
    """The keys in a certificate file; ScenarioError naming ``field`` if it is missing or
    not a certificate."""
    public, secret = read_certificate(path, field)
    return Certificate(public, secret, path, field)


@dataclasses.dataclass(frozen=True)
class LinkKeys:
    """The certificates named by ``hardware.keys``."""

    robot: Certificate
    controller: Certificate
    teleops: tuple[Certificate, ...]

    @classmethod
    def from_config(cls, config: HardwareConfig) -> LinkKeys | None:
        """None when the scenario names no keys (the link in the clear, loopback only)."""
        keys = config.keys
        if not keys.robot and not keys.controller:
            return None
        return cls(
            robot=load_certificate(keys.robot, "hardware.keys.robot"),
            controller=load_certificate(keys.controller, "hardware.keys.controller"),
            teleops=tuple(
                load_certificate(path, f"hardware.keys.teleops[{i}]")
                for i, path in enumerate(keys.teleops)
            ),
        )


def serve_securely(socket: zmq.Socket, own: Certificate, who: str) -> None:
    """Makes ``socket`` (before its bind) a CurveZMQ server with ``own`` keys; its clients
    are checked by the AllowList of its context. Fail closed: with no handler answering
    (none started, or its thread gone) every client is refused (ZMQ_ZAP_ENFORCE_DOMAIN;
    without it libzmq 4.3 lets in any client that knows the server's public key)."""
    socket.curve_secretkey = own.require_secret(who)
    socket.curve_publickey = own.public
    socket.curve_server = True
    socket.zap_domain = ZAP_DOMAIN
    socket.setsockopt(zmq.ZAP_ENFORCE_DOMAIN, 1)


def connect_securely(socket: zmq.Socket, own: Certificate, server: Certificate, who: str):
    """Makes ``socket`` (before its connect) a CurveZMQ client with ``own`` keys that
    talks to ``server`` only."""
    socket.curve_secretkey = own.require_secret(who)
    socket.curve_publickey = own.public
    socket.curve_serverkey = server.public


def announce_clear_link(who: str, config: HardwareConfig) -> None:
    """Says at start-up that the link runs without keys (allowed on loopback only)."""
    print(
        f"{who}: running without CurveZMQ keys (hardware.keys empty): the link is "
        f"unauthenticated and unencrypted, for development on loopback "
        f"({config.state_endpoint}, {config.command_endpoint}); see smartgait-keys",
        file=sys.stderr,
        flush=True,
    )


class AllowList:
    """A context's ZAP handler: CurveZMQ clients whose public key is in ``allowed`` get
    in, every other client (and every other mechanism on a served socket) is refused.

    A thread answers libzmq's requests (one per connection attempt, not per message).
    Start it before binding the served sockets and stop it after closing them; while no
    handler answers, serve_securely's sockets refuse every client. Counts what it
    accepted and refused (``accepted``, ``refused``) and keeps the last refused key
    (``last_refused``) for the logs; ``alive`` is False once its thread has ended.
    """

    def __init__(self, context: zmq.Context, allowed: tuple[Certificate, ...]):
        self._context = context
        self._allowed = frozenset(z85.decode(c.public) for c in allowed)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.accepted = 0
        self.refused = 0
        self.last_refused = b""

    def start(self) -> AllowList:
        self._thread = threading.Thread(target=self._run, name="zap-allow-list", daemon=True)
        self._thread.start()
        if not self._ready.wait(5.0):
            self.stop()
            raise RuntimeError("the ZAP handler did not start within 5 s")
        if self._error is not None:
            raise RuntimeError(f"the ZAP handler could not start: {self._error}")
        return self

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=1.0)
            self._thread = None

    def __enter__(self) -> AllowList:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        try:
            handler = self._context.socket(zmq.REP)
            handler.setsockopt(zmq.LINGER, 0)
            handler.bind(ZAP_ENDPOINT)
        except zmq.ZMQError as e:
            self._error = e
            self._ready.set()
            return
        self._ready.set()
        try:
            while not self._stop.is_set():
                if handler.poll(ZAP_POLL_MS):
                    request = handler.recv_multipart()
                    try:
                        answer = self._answer(request)
                    except Exception:  # noqa: BLE001 - a request it cannot read is refused
                        self.refused += 1
                        answer = [
                            b"1.0",
                            request[1] if len(request) > 1 else b"",
                            b"400",
                            b"malformed ZAP request",
                            b"",
                            b"",
                        ]
                    handler.send_multipart(answer)
        finally:
            handler.close()

    def _answer(self, request: list[bytes]) -> list[bytes]:
        """RFC 27: version, request id, domain, address, identity, mechanism, credentials."""
        version, request_id = request[0], request[1]
        mechanism = request[5] if len(request) > 5 else b""
        key = request[6] if len(request) > 6 else b""
        if version == b"1.0" and mechanism == b"CURVE" and key in self._allowed:
            self.accepted += 1
            return [b"1.0", request_id, b"200", b"OK", b"", b""]
        self.refused += 1
        self.last_refused = z85.encode(key) if len(key) == 32 else mechanism
        return [b"1.0", request_id, b"400", b"not on the allow-list", b"", b""]


def generate_keys(directory: Path, names: tuple[str, ...] = ROLES) -> list[Path]:
    """Makes ``NAME.key`` (public) and ``NAME.key_secret`` (secret, readable by its owner
    only) in ``directory`` for each name; refuses to overwrite a certificate."""
    for name in names:
        if not KEY_NAME.fullmatch(name):
            raise ValueError(f"key name {name!r}: letters, digits, '-' and '_' only")
    if len(set(names)) != len(names):
        raise ValueError(f"key names {', '.join(names)}: each once")
    directory.mkdir(parents=True, exist_ok=True)
    for name in names:
        for path in (directory / f"{name}.key", directory / f"{name}.key_secret"):
            if path.exists():
                raise FileExistsError(f"{path} exists: remove it first to make a new key")
    made = []
    umask = os.umask(0o077)  # the secret is never readable by others, not even briefly
    try:
        for name in names:
            public, secret = zmq.auth.create_certificates(str(directory), name)
            os.chmod(public, 0o644)
            made += [Path(public), Path(secret)]
    finally:
        os.umask(umask)
    return made


__all__ = [
    "AllowList",
    "Certificate",
    "LinkKeys",
    "announce_clear_link",
    "connect_securely",
    "generate_keys",
    "load_certificate",
    "serve_securely",
]
