"""The rendered camera world (`source.kind: sim_camera`): a textured room around the simulator's loop, drawn by
OpenGL (moderngl, headless through EGL) from a robot driving it with a monocular camera; noisy odometry for the
run's motion model and exact ground truth. Deterministic from `source.seed` (default: the run's `seed`).

The walls, the floor and a few pillars carry procedural corner-rich textures (random rectangles, from the seed).
Each frame is rendered with the camera model's own intrinsics and mounting (`measurement.model: camera`), into two
targets: the grey image the camera adapter sees, and the world point under every pixel, which gives the run its
ground truth for landmarks and matches (the renderer knows what each pixel shows). The shaders are scene.vert and
scene.frag beside this file.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pydantic import Field, PositiveFloat

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.models.camera import Camera
from slamcore.sources.base import CAMERA, POINTS, Step
from slamcore.sources.sim import SimOptions, SimSource

HERE = Path(__file__).parent
TEXTURE_PX = 1024


class SimCameraOptions(SimOptions):
    kind: str = Field("sim_camera", description="this source")
    steps: int = Field(600, gt=0, le=10**6, description="frames")
    dt: float = Field(0.1, gt=0, le=60, description="seconds per frame (1 / frame rate)")
    loop: tuple[PositiveFloat, PositiveFloat] = Field((20.0, 10.0), description="loop size [m]")
    corner_radius: float = Field(2.0, gt=0, description="radius of the loop's corners [m]")
    landmarks: int = Field(0, ge=0, description="unused: the room's texture makes the landmarks")
    room_margin: float = Field(4.0, gt=0, description="walls this far outside the loop [m]")
    wall_height: float = Field(3.0, gt=0, description="[m]")
    texture_m: float = Field(8.0, gt=0, description="one texture tile covers this many metres")
    pillars: int = Field(3, ge=0, le=1000, description="boxes inside the loop")


def texture(rng: np.random.Generator, n: int = TEXTURE_PX) -> np.ndarray:
    """A corner-rich grey texture (n, n) uint8: random dark and bright rectangles on a mid-grey ground."""
    img = np.full((n, n), 128, np.uint8)
    for _ in range(n // 2):
        x, y = rng.integers(0, n, 2)
        w, h = rng.integers(n // 40, n // 8, 2)
        img[y:y + h, x:x + w] = rng.choice([15, 60, 100, 160, 200, 245])
    return img


def quad(p0, p1, p2, p3, size_u: float, size_v: float, layer: int, tile: float) -> np.ndarray:
    """Two triangles (6 vertices of x, y, z, u, v, layer) of the quad p0 p1 p2 p3, textured at `tile` m."""
    uv = np.array([[0, 0], [size_u, 0], [size_u, size_v], [0, size_v]]) / tile
    p = np.array([p0, p1, p2, p3], float)
    order = [0, 1, 2, 0, 2, 3]
    return np.column_stack([p[order], uv[order], np.full(6, layer)])


def box(cx: float, cy: float, half: float, height: float, layer: int, tile: float) -> list[np.ndarray]:
    c = [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half), (cx - half, cy + half)]
    faces = []
    for a, b in zip(c, c[1:] + c[:1], strict=True):
        faces.append(quad((*a, 0), (*b, 0), (*b, height), (*a, height), 2 * half, height, layer, tile))
    faces.append(quad((*c[0], height), (*c[1], height), (*c[2], height), (*c[3], height), 2 * half, 2 * half,
                      layer, tile))
    return faces


def gl_projection(cam: Camera, near: float = 0.05, far: float = 200.0) -> np.ndarray:
    """The OpenGL projection of the pinhole model, pixel centres at integer (u, v) as in OpenCV, row 0 on top."""
    W, H = cam.width, cam.height_px
    cu, cv = cam.cu + 0.5, cam.cv + 0.5
    return np.array([[2 * cam.fku / W, 0, 1 - 2 * cu / W, 0],
                     [0, 2 * cam.fkv / H, 2 * cv / H - 1, 0],
                     [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
                     [0, 0, -1, 0]])


class SimCameraSource(SimSource):
    kind = "sim_camera"
    Options = SimCameraOptions

    def __init__(self, options: SimCameraOptions, config):
        if not isinstance(config.measurement, Camera):
            raise ConfigError("source.kind: sim_camera needs measurement.model: camera")
        super().__init__(options, config)
        self._ctx = None

    def _place_landmarks(self) -> np.ndarray:
        return np.zeros((0, 2))

    def landmarks(self) -> None:
        return None

    def scene(self) -> np.ndarray:
        """The room's triangles (N, 6): x, y, z, u, v, texture layer."""
        o = self.options
        w, h = o.loop
        X, Y, Z, t = w / 2 + o.room_margin, h / 2 + o.room_margin, o.wall_height, o.texture_m
        faces = [
            quad((-X, -Y, 0), (X, -Y, 0), (X, -Y, Z), (-X, -Y, Z), 2 * X, Z, 0, t),
            quad((X, -Y, 0), (X, Y, 0), (X, Y, Z), (X, -Y, Z), 2 * Y, Z, 1, t),
            quad((X, Y, 0), (-X, Y, 0), (-X, Y, Z), (X, Y, Z), 2 * X, Z, 2, t),
            quad((-X, Y, 0), (-X, -Y, 0), (-X, -Y, Z), (-X, Y, Z), 2 * Y, Z, 3, t),
            quad((-X, -Y, 0), (X, -Y, 0), (X, Y, 0), (-X, Y, 0), 2 * X, 2 * Y, 4, t),
        ]
        inner = max(w / 2 - o.corner_radius - 1.0, 0.5)
        for i, cx in enumerate(np.linspace(-inner, inner, o.pillars) if o.pillars > 1 else [0.0] * o.pillars):
            faces += box(cx, 0.0, 0.4, 2.0, 5 + i % 2, 4.0)
        return np.vstack(faces).astype("f4")

    def _renderer(self):
        import moderngl

        cam = self.config.measurement
        try:
            ctx = moderngl.create_standalone_context(backend="egl")
        except Exception as exc:
            raise ConfigError(f"source.kind: sim_camera needs OpenGL 3.3 through EGL ({exc}); install Mesa's EGL "
                              "(libegl1, libgl1-mesa-dri) or a GPU driver") from None
        prog = ctx.program(vertex_shader=(HERE / "scene.vert").read_text(),
                           fragment_shader=(HERE / "scene.frag").read_text())
        layers = np.stack([texture(np.random.default_rng([self.seed, 0x7E7, i])) for i in range(7)])
        tex = ctx.texture_array((TEXTURE_PX, TEXTURE_PX, len(layers)), 1, layers.tobytes())
        tex.build_mipmaps()
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = True
        tex.anisotropy = 8.0
        vbo = ctx.buffer(self.scene().tobytes())
        vao = ctx.vertex_array(prog, [(vbo, "3f 2f 1f", "in_pos", "in_uv", "in_layer")])
        size = (cam.width, cam.height_px)
        grey = ctx.renderbuffer(size, 1, dtype="f1")
        world = ctx.renderbuffer(size, 4, dtype="f4")
        fbo = ctx.framebuffer([grey, world], ctx.depth_renderbuffer(size))
        self._ctx = (ctx, prog, tex, vao, fbo)

    def render(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The grey image (H, W) uint8 and the world point under each pixel (H, W, 3) float32 (NaN: nothing) at
        a robot pose."""
        if self._ctx is None:
            self._renderer()
        ctx, prog, tex, vao, fbo = self._ctx
        with ctx:  # its own context current: a GPU backend in the same process has another
            return self._draw(ctx, prog, tex, vao, fbo, pose)

    def _draw(self, ctx, prog, tex, vao, fbo, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cam = self.config.measurement
        view = np.eye(4)
        view[:3, :3] = np.diag([1.0, -1.0, -1.0]) @ cam.rotation_cw(pose[2])
        view[:3, 3] = -view[:3, :3] @ cam.position(pose)
        prog["mvp"].write((gl_projection(cam) @ view).T.astype("f4").tobytes())
        fbo.use()
        ctx.enable(ctx.DEPTH_TEST)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        tex.use(0)
        vao.render()
        W, H = cam.width, cam.height_px
        img = np.frombuffer(fbo.read(components=1, attachment=0), np.uint8).reshape(H, W)[::-1]
        pts = np.frombuffer(fbo.read(components=4, attachment=1, dtype="f4"), np.float32).reshape(H, W, 4)[::-1]
        xyz = np.where(pts[..., 3:4] > 0.5, pts[..., :3], np.nan)
        return np.ascontiguousarray(img), np.ascontiguousarray(xyz)

    def length(self) -> int:
        return self.options.steps

    def carries_ids(self) -> bool:
        """Images only: the camera sensor tracks the corners and gives their ids."""
        return False

    def steps(self) -> Iterator[Step]:
        o = self.options
        for k, (controls, truth) in enumerate(self.motion()):
            image, points = self.render(truth)
            yield Step(t=(k + 1) * o.dt, controls=controls, z=np.zeros((0, 2)), truth=truth,
                       raw={CAMERA: image, POINTS: points})


@hookimpl
def register_sources(register):
    register(SimCameraSource)
