"""A minimal viser websocket client: what the browser sends for a gizmo drag or a GUI edit.

Used to drive the real GUI callbacks without a browser (and as the connected client of the
bench). Messages are viser's own message classes, msgpack-encoded as the JS client does."""

from __future__ import annotations

import threading

import msgspec
import viser
import zstandard
from viser import _messages
from websockets.sync.client import connect


class ViserClient:
    def __init__(self, url: str) -> None:
        ws_url = url.replace("http://", "ws://")
        self.ws = connect(ws_url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
        self.received = 0
        self.bytes = 0
        self.labels: dict[str, str] = {}  # GUI element label -> uuid, as the server sent them
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        # viser counts a client as connected once it reports its camera
        self.send(_messages.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, -1.0, 1.0), fov=1.0, near=0.01, far=100.0,
            image_height=480, image_width=640, look_at=(0.0, 0.4, 0.0), up_direction=(0, 0, 1.0),
        ))  # fmt: skip

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - closed
                return
            self.received += 1
            self.bytes += len(msg)
            if isinstance(msg, bytes) and len(msg) >= 16:  # viser's framing: sizes, zstd msgpack
                n = int.from_bytes(msg[8:16], "little")
                inner = zstandard.ZstdDecompressor().decompress(
                    msg[16 : 16 + n], max_output_size=int.from_bytes(msg[:8], "little")
                )
                self._find_labels(msgspec.msgpack.decode(inner))

    def _find_labels(self, obj) -> None:  # noqa: ANN001
        """Record every (label, uuid) of the GUI elements in a decoded server message."""
        if isinstance(obj, dict):
            props = obj.get("props")
            label = props.get("label") if isinstance(props, dict) else obj.get("label")
            if isinstance(label, str) and isinstance(obj.get("uuid"), str):
                self.labels[label] = obj["uuid"]
            for v in obj.values():
                self._find_labels(v)
        elif isinstance(obj, list):
            for v in obj:
                self._find_labels(v)

    def send(self, message: _messages.Message) -> None:
        self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def drag_gizmo(self, name: str, wxyz, position) -> None:  # noqa: ANN001
        self.send(_messages.TransformControlsUpdateMessage(
            name=name, wxyz=tuple(float(v) for v in wxyz),
            position=tuple(float(v) for v in position),
        ))  # fmt: skip

    def set_gui(self, uuid: str, value) -> None:  # noqa: ANN001
        self.send(_messages.GuiUpdateMessage(uuid=uuid, updates={"value": value}))

    def close(self) -> None:
        self._stop.set()
        self.ws.close()
        self._reader.join(timeout=2)
