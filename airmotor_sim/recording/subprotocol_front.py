"""A TCP front for live_view's WebSocket server that also takes the protocol's former name.

foxglove-sdk's server (every release up to the pinned one; rust/foxglove/src/websocket/
handshake.rs, ``do_handshake``) answers HTTP 400 to a client that does not ask for the
subprotocol ``foxglove.sdk.v1``. Lichtblick and older Foxglove apps ask for
``foxglove.websocket.v1``, the same protocol under its former name (the frames are the
same). The front listens where the user asked live_view to, and passes every
connection on to the server, which listens on a free port of 127.0.0.1: a handshake
that asks for ``foxglove.websocket.v1`` and not ``foxglove.sdk.v1`` is passed on asking
for ``foxglove.sdk.v1``, and the server's answer goes back naming
``foxglove.websocket.v1``; everything else passes unchanged, both ways. The handshake's
Sec-WebSocket-Accept depends on the client's key only, so it stays valid.

Plain sockets and threads (two per connection, a viewer or two at a time): no ROS, no
foxglove, nothing to install.
"""

from __future__ import annotations

import socket
import threading

from airmotor_sim.recording.live import FORMER_SUBPROTOCOL, SUBPROTOCOL

#: The end of an HTTP head.
HEAD_END = b'\r\n\r\n'
#: Longest handshake head taken (a browser's is well under 8 KiB).
MAX_HEAD = 64 * 1024
#: Bytes moved per read once the connection is open.
CHUNK = 64 * 1024
_PROTOCOL_HEADER = b'sec-websocket-protocol'


def _header_name(line: bytes) -> bytes:
    return line.split(b':', 1)[0].strip().lower()


def _protocol_line(subprotocol: str) -> bytes:
    return b'Sec-WebSocket-Protocol: ' + subprotocol.encode()


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """Return the handshake request to pass on, and whether it asked for the former name.

    Parameters
    ----------
    head : bytes
        The client's HTTP request head, up to and without the blank line.

    Returns
    -------
    tuple of bytes and bool
        The head with its Sec-WebSocket-Protocol header(s) replaced by one asking for
        :data:`SUBPROTOCOL` if the client asked for :data:`FORMER_SUBPROTOCOL` and not
        for SUBPROTOCOL (then True); else the head unchanged (False).
    """
    lines = head.split(b'\r\n')
    offered = [value.strip().decode('latin-1') for line in lines[1:]
               if _header_name(line) == _PROTOCOL_HEADER
               for value in line.split(b':', 1)[1].split(b',')]
    if SUBPROTOCOL in offered or FORMER_SUBPROTOCOL not in offered:
        return head, False
    kept = [line for line in lines if _header_name(line) != _PROTOCOL_HEADER]
    kept.append(_protocol_line(SUBPROTOCOL))
    return b'\r\n'.join(kept), True


def rewrite_response(head: bytes) -> bytes:
    """Return the server's handshake response with :data:`FORMER_SUBPROTOCOL` as its choice.

    The answer to a request that :func:`rewrite_request` rewrote: the client asked for
    the former name, so the server's choice must be given back under it (a WebSocket
    client fails a handshake whose protocol it did not offer).

    Parameters
    ----------
    head : bytes
        The server's HTTP response head (``101 Switching Protocols``, or its refusal),
        up to and without the blank line.

    Returns
    -------
    bytes
        The head with the Sec-WebSocket-Protocol header (if any) naming the former name.
    """
    return b'\r\n'.join(_protocol_line(FORMER_SUBPROTOCOL)
                        if _header_name(line) == _PROTOCOL_HEADER else line
                        for line in head.split(b'\r\n'))


def _read_head(connection: socket.socket) -> tuple[bytes, bytes] | None:
    """Read an HTTP head; return it and the bytes after it, or None if it never ends."""
    data = b''
    while HEAD_END not in data:
        if len(data) > MAX_HEAD:
            return None
        chunk = connection.recv(CHUNK)
        if not chunk:
            return None
        data += chunk
    head, rest = data.split(HEAD_END, 1)
    return head, rest


def _pump(source: socket.socket, sink: socket.socket) -> None:
    """Copy bytes until either side closes, then close the sink's sending half."""
    try:
        while chunk := source.recv(CHUNK):
            sink.sendall(chunk)
    except OSError:
        pass
    try:
        sink.shutdown(socket.SHUT_WR)
    except OSError:
        pass


class SubprotocolFront:
    """Listen on ``host``:``port`` and pass each connection on to 127.0.0.1:``server_port``.

    Parameters
    ----------
    host : str
        Address to listen on (as live_view's ``host``).
    port : int
        TCP port to listen on (0: any free port, see :attr:`port`).
    server_port : int
        Port of the WebSocket server on 127.0.0.1.

    Raises
    ------
    OSError
        If ``host``:``port`` cannot be listened on.
    """

    def __init__(self, host: str, port: int, server_port: int) -> None:
        self._server_port = server_port
        self._listener = socket.create_server((host, port))
        self._connections: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._accept, name='subprotocol_front',
                                        daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        """The TCP port the front listens on."""
        return self._listener.getsockname()[1]

    def _accept(self) -> None:
        while True:
            try:
                client, _address = self._listener.accept()
            except OSError:         # the listener was closed: stop()
                return
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        opened = [client]
        with self._lock:
            self._connections.add(client)
        try:
            request = _read_head(client)
            if request is None:
                return
            head, rest = request
            head, former = rewrite_request(head)
            server = socket.create_connection(('127.0.0.1', self._server_port))
            opened.append(server)
            with self._lock:
                self._connections.add(server)
            server.sendall(head + HEAD_END + rest)
            if former:
                response = _read_head(server)
                if response is None:
                    return
                head, rest = response
                client.sendall(rewrite_response(head) + HEAD_END + rest)
            upstream = threading.Thread(target=_pump, args=(client, server), daemon=True)
            upstream.start()
            _pump(server, client)
            upstream.join()
        except OSError:
            pass
        finally:
            with self._lock:
                self._connections.difference_update(opened)
            for connection in opened:
                connection.close()

    def stop(self) -> None:
        """Stop listening and close every connection."""
        try:
            self._listener.shutdown(socket.SHUT_RDWR)      # wakes the accept() waiting
        except OSError:
            pass
        self._listener.close()
        with self._lock:
            connections, self._connections = self._connections, set()
        for connection in connections:
            try:
                connection.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            connection.close()
        self._thread.join()
