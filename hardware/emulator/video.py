"""The emulator's virtual cameras: the twin rendered from the rig's cameras, served as MJPEG.

    cams = VirtualCameras(twin, width=1280, height=960)      # in the physics thread
    server = MJPEGServer(cams.names)
    base = server.start()                                    # 'http://127.0.0.1:PORT'
    while running:
        twin.step(...)
        for name, image in cams.render().items():
            server.publish(name, image)
    # a client: Camera(CameraConfig(server.url("cam_xz"), width=1280, height=960))

MuJoCo rendering needs the GL context of the thread that created it and the twin's data must
not change under it, so ``render`` belongs in the thread that steps the twin; the HTTP
handler threads only send the latest JPEG that was published.
"""

from __future__ import annotations

import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Sequence

import cv2
import numpy as np

from ..vision.camera_model import CameraModel

__all__ = ["VirtualCameras", "MJPEGServer"]

BOUNDARY = "tdcrframe"


class VirtualCameras:
    """Clean BGR frames of the twin's current state from its scene cameras.

    twin: a ``tdcr_twin.sim.twin.Twin`` built with ``scene=True`` (the rig's cameras cam_xz and
        cam_yz, the yellow ``tip_marker`` ball on the tip disk).
    names: cameras to render.
    width, height: frame size [px], at most the scene's offscreen buffer (1280x960).

    No overlays; shadows, reflections and multisampling are off (they cost most of the
    time on a CPU renderer and nothing the tracker needs); tendon-hole sites are hidden,
    the marker is drawn. ``models()`` gives each camera's exact ``CameraModel``.
    """

    def __init__(self, twin, names: Sequence[str] = ("cam_xz", "cam_yz"), width: int = 1280, height: int = 960):
        import mujoco

        self._mujoco = mujoco
        self.twin = twin
        self.model, self.data = twin.physics.model.ptr, twin.physics.data.ptr
        names = tuple(names)
        if not names:
            raise ValueError("names must list at least one camera")
        all_cams = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(self.model.ncam)]
        missing = [n for n in names if n not in all_cams]
        if missing:
            raise ValueError(f"no camera(s) {missing} in the model; cameras: "
                             f"{all_cams or 'none (build the Twin with scene=True)'}")
        if isinstance(width, bool) or isinstance(height, bool) or int(width) < 1 or int(height) < 1:
            raise ValueError(f"width and height must be integers >= 1, got {width!r} x {height!r}")
        self.width, self.height = int(width), int(height)
        vis = self.model.vis.global_
        if vis.offwidth < self.width or vis.offheight < self.height:
            raise ValueError(f"{self.width}x{self.height} exceeds the model's offscreen buffer "
                             f"{vis.offwidth}x{vis.offheight}")
        self.marker_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "tip_marker")
        if self.marker_geom < 0:
            raise ValueError("the model has no geom 'tip_marker': nothing for the cameras to track")
        self.names = names
        self.cam_ids = {n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, n) for n in names}
        # no multisampling: the offscreen buffer takes offsamples when the context is made
        samples = self.model.vis.quality.offsamples
        self.model.vis.quality.offsamples = 0
        try:
            self.renderer = mujoco.Renderer(self.model, self.height, self.width)
        finally:
            self.model.vis.quality.offsamples = samples
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = [1, 1, 1, 0, 0, 0]  # tendon-hole (3) and tip (4) sites hidden
        self.option.geomgroup[int(self.model.geom_group[self.marker_geom])] = 1  # the marker drawn

    def render(self) -> dict[str, np.ndarray]:
        """{camera name: (height, width, 3) uint8 BGR image} of the twin's current state.
        Call from the thread that created this object (the one that steps the twin)."""
        self.twin.fresh_data()  # positions of the state just reached, not of the step before
        out = {}
        for name in self.names:
            self.renderer.update_scene(self.data, camera=self.cam_ids[name], scene_option=self.option)
            rgb = self.renderer.render()
            out[name] = np.ascontiguousarray(rgb[:, :, ::-1])
        return out

    def models(self) -> dict[str, CameraModel]:
        """{camera name: its exact CameraModel at this size} (``CameraModel.from_mujoco``)."""
        self.twin.fresh_data()
        return {n: CameraModel.from_mujoco(self.model, self.data, n, self.width, self.height) for n in self.names}

    def marker_position(self) -> np.ndarray:
        """(3,) centre of the tip marker ball in the base frame [m] (what the cameras track)."""
        return self.twin.fresh_data().geom_xpos[self.marker_geom].copy()

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> "VirtualCameras":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


class _Stream:
    """The latest JPEG of one camera and the condition its clients wait on."""

    def __init__(self):
        self.cond = threading.Condition()
        self.jpeg: bytes | None = None
        self.seq = 0
        self.dropout = False


class MJPEGServer:
    """Virtual cameras over HTTP: ``GET /NAME.mjpg`` streams multipart/x-mixed-replace JPEGs
    (what FFMPEG, browsers and IP cameras speak), ``GET /NAME.jpg`` returns the latest one.

    names: the streams served.
    jpeg_quality: JPEG quality of the published frames (0-100).

    ``publish`` encodes a frame and wakes the stream's clients; each client is sent the
    latest frame only (a slow client skips frames rather than falling behind).
    ``dropout(name, True)`` is a fault switch: the stream keeps its connections but sends
    no frames until it is switched off.
    """

    def __init__(self, names: Sequence[str] = ("cam_xz", "cam_yz"), *, jpeg_quality: int = 90):
        names = tuple(names)
        if not names or any(not isinstance(n, str) or not n or "/" in n for n in names):
            raise ValueError(f"names must be non-empty stream names without '/', got {names!r}")
        if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int) or not 0 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be an integer 0-100, got {jpeg_quality!r}")
        self.names = names
        self.jpeg_quality = jpeg_quality
        self._streams = {n: _Stream() for n in names}
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._conns: set[socket.socket] = set()
        self._conns_lock = threading.Lock()
        self.base_url = ""

    # --- server ----------------------------------------------------------------------------
    def start(self, host: str = "127.0.0.1", port: int = 0) -> str:
        """Serve on host:port (0: a free port) from a background thread; returns the base URL."""
        if self._httpd is not None:
            raise RuntimeError(f"the server is already running at {self.base_url}")
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"

            def log_message(self, *args):  # quiet: the emulator logs what matters
                pass

            def do_GET(self):
                server._handle(self)

        self._stopping.clear()
        self._httpd = ThreadingHTTPServer((host, int(port)), Handler)
        self._httpd.daemon_threads = True
        h, p = self._httpd.server_address[:2]
        self.base_url = f"http://{h}:{p}"
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="mjpeg server", daemon=True)
        self._thread.start()
        return self.base_url

    def url(self, name: str) -> str:
        """The MJPEG stream URL of camera ``name``."""
        self._stream(name)
        if not self.base_url:
            raise RuntimeError("the server is not running: call start() first")
        return f"{self.base_url}/{name}.mjpg"

    def _stream(self, name: str) -> _Stream:
        try:
            return self._streams[name]
        except KeyError:
            raise ValueError(f"no stream {name!r}; streams: {list(self.names)}") from None

    def publish(self, name: str, image_bgr: np.ndarray) -> int:
        """JPEG-encode a (h, w, 3) uint8 BGR frame as the stream's latest and wake its
        clients; returns the frame's sequence number."""
        st = self._stream(name)
        img = np.asarray(image_bgr)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"expected a (h, w, 3) uint8 BGR image, got {img.dtype} {img.shape}")
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise RuntimeError("OpenCV could not encode the frame as JPEG")
        with st.cond:
            st.jpeg = buf.tobytes()
            st.seq += 1
            st.cond.notify_all()
            return st.seq

    def dropout(self, name: str, on: bool) -> None:
        """Fault switch: while on, stream ``name`` sends no frames (connections stay open)."""
        st = self._stream(name)
        with st.cond:
            st.dropout = bool(on)
            st.cond.notify_all()

    def stop(self) -> None:
        """Close every client connection, stop the server and join its threads (idempotent)."""
        if self._httpd is None:
            return
        self._stopping.set()
        for st in self._streams.values():
            with st.cond:
                st.cond.notify_all()
        with self._conns_lock:
            for conn in list(self._conns):
                try:
                    conn.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
        self._httpd.shutdown()
        self._httpd.server_close()  # joins the handler threads (ThreadingMixIn.block_on_close)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._httpd, self._thread, self.base_url = None, None, ""

    def __enter__(self) -> "MJPEGServer":
        if self._httpd is None:
            self.start()
        return self

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False

    # --- handlers (HTTP threads) ----------------------------------------------------------
    def _handle(self, req: BaseHTTPRequestHandler) -> None:
        path = req.path.split("?", 1)[0].strip("/")
        name, _, ext = path.rpartition(".")
        if path == "":
            body = "".join(f"/{n}.mjpg\n/{n}.jpg\n" for n in self.names).encode()
            self._send_plain(req, 200, body)
            return
        if name not in self._streams or ext not in ("mjpg", "jpg"):
            self._send_plain(req, 404, f"no stream {path!r}; streams: {list(self.names)}\n".encode())
            return
        st = self._streams[name]
        req.connection.settimeout(2.0)  # a client that stops reading cannot block a thread forever
        with self._conns_lock:
            self._conns.add(req.connection)
        try:
            if ext == "jpg":
                self._send_snapshot(req, st)
            else:
                self._send_stream(req, st)
        except (OSError, ValueError):  # the client went away or the server is stopping
            pass
        finally:
            with self._conns_lock:
                self._conns.discard(req.connection)

    @staticmethod
    def _send_plain(req, code: int, body: bytes) -> None:
        req.send_response(code)
        req.send_header("Content-Type", "text/plain")
        req.send_header("Content-Length", str(len(body)))
        req.end_headers()
        req.wfile.write(body)

    def _send_snapshot(self, req, st: _Stream) -> None:
        with st.cond:
            jpeg = st.jpeg if not st.dropout else None
        if jpeg is None:
            self._send_plain(req, 503, b"no frame published yet (or the stream is in dropout)\n")
            return
        req.send_response(200)
        req.send_header("Content-Type", "image/jpeg")
        req.send_header("Content-Length", str(len(jpeg)))
        req.end_headers()
        req.wfile.write(jpeg)

    def _send_stream(self, req, st: _Stream) -> None:
        req.send_response(200)
        req.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        req.send_header("Cache-Control", "no-cache")
        req.send_header("Connection", "close")
        req.end_headers()
        sent = 0
        while not self._stopping.is_set():
            with st.cond:
                while not self._stopping.is_set() and (st.dropout or st.jpeg is None or st.seq == sent):
                    st.cond.wait(0.25)
                if self._stopping.is_set():
                    return
                jpeg, sent = st.jpeg, st.seq
            head = (f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n").encode()
            req.wfile.write(head + jpeg + b"\r\n")
            req.wfile.flush()
