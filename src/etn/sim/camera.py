"""Top-down orthographic RGB-D heightmap rendered in one ``getCameraImage`` call.

Instead of Ravens' three perspective cameras fused into a heightmap, we render
the heightmap directly: a camera straight above the workspace centre with an
orthographic projection whose image rectangle is exactly the workspace
(x 0.5 m over 160 columns, y 1.0 m over 320 rows, 3.125 mm per pixel).

Conventions (``etn.geometry``): ``depth[u, v]`` is the height above the table
(m) at the cell centred on x = x0 + (v + .5) ps, y = y0 + (u + .5) ps. The near
clipping plane sits at the top of the bounds (z = 0.28 m), so anything above it,
such as the retreated robot, is not seen; the table reads 0 height.

Two TinyRenderer facts (measured, see tests/sim/test_camera.py) shape the matrix:

* It samples pixel i at screen coordinate i, the pixel's *corner*, so the
  projection window is shifted by half a pixel to sample cell centres.
* PyBullet reads near/far back out of the projection matrix *as if it were a
  perspective one*, clips fragments nearer than that near, and returns
  ``zbuf = f/(f-n) * (1 - n/d)`` for eye distance d. So the z row of our
  matrix is the perspective z row for the near/far we want, while the x, y and
  w rows are orthographic; ``d = n / (1 - zbuf (f-n)/f)`` is then exact.

Each cell reports the highest of ``supersample`` x ``supersample`` samples (default 2 x 2,
1.6 mm apart), with the colour and body of that sample, as Ravens' heightmap keeps the
highest of the camera points falling in a cell: thin parts (a fixture's 2 mm walls, a
1 mm zone outline) then show in every cell they cross, not only where a cell centre
lands on them.

Speed: the table has no visual shape (pixels where nothing is drawn are painted
the table colour in numpy), and the bodies in ``world.camera_hidden_ids`` (the
robot and effector) are made transparent for the call, since TinyRenderer skips
alpha-0 shapes. Rasterising the Panda's meshes would otherwise cost ~15 ms per
image, and the arm may wait low over the scene (the suction primitive retreats only
5 cm): hidden, it is never in the heightmap (tests/sim/test_suction.py).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from etn import geometry
from etn.sim.world import TABLE_RGBA

#: Table colour as uint8 rgb, painted where no body is drawn.
TABLE_RGB = np.round(np.asarray(TABLE_RGBA[:3]) * 255).astype(np.uint8)

#: Identifies how observations are drawn (recorded with demonstrations).
RENDERER = "etn.sim.camera/orthographic-tinyrenderer-v2-max2x2"
#: Height of the camera above the table (m). Any value above the bounds works
#: for an orthographic camera; it only moves the clipping planes.
EYE_HEIGHT = 1.0
#: Light straight down; ambient + diffuse = 1 so a flat top face shows its exact rgb.
LIGHT = dict(lightDirection=[0, 0, 1], lightColor=[1, 1, 1], lightDistance=10.0,
             lightAmbientCoeff=0.6, lightDiffuseCoeff=0.4, lightSpecularCoeff=0.0, shadow=0)


def ortho_matrix(left: float, right: float, bottom: float, top: float,
                 near: float, far: float) -> list[float]:
    """Orthographic x/y projection with a perspective-style z row (see module docstring).

    Window edges in the camera frame (m), near/far as eye distances (m);
    returns 16 floats in column-major order, as PyBullet wants.
    """
    m = np.array([
        [2 / (right - left), 0, 0, -(right + left) / (right - left)],
        [0, 2 / (top - bottom), 0, -(top + bottom) / (top - bottom)],
        [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0, 0, 0, 1],
    ])
    return m.T.reshape(-1).tolist()


class HeightmapCamera:
    """Orthographic top-down camera over ``bounds`` with ``pixel_size`` cells.

    ``render(world)`` returns ``{"color": uint8 (H, W, 3), "depth": float32 (H, W)
    heights above the table in m, "segmentation": int32 (H, W) body ids, -1 for the
    ground or nothing}`` with (H, W) = ``geometry.heightmap_shape(bounds, pixel_size)``;
    each cell is the highest of ``supersample`` x ``supersample`` samples spread evenly
    over it (1: the cell centre only).
    """

    def __init__(self, bounds=geometry.BOUNDS, pixel_size: float = geometry.PIXEL_SIZE, supersample: int = 2):
        if int(supersample) != supersample or supersample < 1:
            raise ValueError(f"supersample must be a positive integer, got {supersample!r}")
        self.bounds = np.asarray(bounds, dtype=np.float64)
        self.pixel_size = float(pixel_size)
        self.supersample = int(supersample)
        self.height, self.width = geometry.heightmap_shape(self.bounds, self.pixel_size)
        (x0, x1), (y0, y1), (z0, z1) = self.bounds
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        self.eye_z = z0 + EYE_HEIGHT
        # Looking down -z with "up" = +y: image columns run along +x and rows
        # along -y (row 0 at y max); render() flips the rows into the u = +y convention.
        self.view = [float(v) for v in
                     _look_at(eye=(cx, cy, self.eye_z), target=(cx, cy, z0), up=(0, 1, 0))]
        # Near plane at the top of the bounds hides everything above z1; the far
        # plane sits a little below the table so the table itself is drawn.
        self.near = self.eye_z - z1
        self.far = self.eye_z - z0 + 0.05
        # Half-sample shift: TinyRenderer samples pixel i at the window edge + i pixels.
        hw, hh, half = 0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * self.pixel_size / self.supersample
        self.proj = ortho_matrix(-hw + half, hw + half, -hh + half, hh + half, self.near, self.far)

    def render(self, world) -> dict[str, np.ndarray]:
        """Render the heightmap of ``world`` (see class docstring for shapes)."""
        p = world.p
        k = self.supersample
        shape = (self.height * k, self.width * k)
        with _hidden(p, world.camera_hidden_ids):
            _, _, rgba, zbuf, seg = p.getCameraImage(
                shape[1], shape[0], viewMatrix=self.view, projectionMatrix=self.proj,
                renderer=p.ER_TINY_RENDERER, **LIGHT)
        # [::-1] flips rows from "row 0 at y max" into the u = +y convention.
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)[::-1]
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(shape)[::-1]
        seg = np.asarray(seg, dtype=np.int32).reshape(shape)[::-1]
        n, f = np.float32(self.near), np.float32(self.far)
        dist = n / (1.0 - zbuf * ((f - n) / f))  # eye distance, inverting PyBullet's zbuf
        table = (seg < 0) | (seg == world.ground_id)  # nothing drawn there but the table
        height = np.where(table, np.float32(-1.0),
                          np.maximum(np.float32(self.eye_z - self.bounds[2, 0]) - dist, 0.0))
        if k > 1:  # each cell keeps its highest sample (the table below anything drawn)
            blocks = (self.height, k, self.width, k)
            order = height.reshape(blocks).transpose(0, 2, 1, 3).reshape(self.height, self.width, k * k)
            best = order.argmax(-1)[..., None]
            pick = lambda a: np.take_along_axis(  # noqa: E731
                a.reshape(blocks + a.shape[2:]).swapaxes(1, 2).reshape(self.height, self.width, k * k, *a.shape[2:]),
                best.reshape(best.shape + (1,) * (a.ndim - 2)), axis=2)[:, :, 0]
            height, rgba, seg, table = pick(height), pick(rgba), pick(seg), pick(table)
        height = np.maximum(height, 0.0)
        color = rgba[:, :, :3].copy()
        color[table] = TABLE_RGB
        return {
            "color": color,
            "depth": height.astype(np.float32),
            "segmentation": np.where(table, -1, seg).astype(np.int32),
        }


@contextmanager
def _hidden(p, body_ids):
    """Make ``body_ids`` transparent (alpha 0) inside the block, then restore their colours."""
    saved = []
    for body in body_ids:
        for shape in p.getVisualShapeData(body):
            link, rgba = shape[1], shape[7]
            saved.append((body, link, rgba))
            p.changeVisualShape(body, link, rgbaColor=[rgba[0], rgba[1], rgba[2], 0.0])
    try:
        yield
    finally:
        for body, link, rgba in saved:
            p.changeVisualShape(body, link, rgbaColor=list(rgba))


def _look_at(eye, target, up) -> np.ndarray:
    """OpenGL look-at view matrix, column-major 16 floats."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m.T.reshape(-1)


_DEFAULT: HeightmapCamera | None = None


def render(world) -> dict[str, np.ndarray]:
    """Render the standard (320, 160) workspace heightmap of ``world``; see :class:`HeightmapCamera`."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = HeightmapCamera()
    return _DEFAULT.render(world)


# --------------------------------------------------------------------------- perspective RGB-D
@dataclass(frozen=True)
class CameraSpec:
    """A pinhole RGB-D camera: what a calibrated real one gives (``etn.perception``'s model).

    image_size: (rows, cols). intrinsics: K (3, 3), pixel (r, c) centred at image
    coordinates (c, r). extrinsics: T (4, 4), camera frame (x right, y down, z forward)
    -> world (robot base) frame. near, far: clipping distances (m) along the optical axis.
    """

    image_size: tuple[int, int]
    intrinsics: tuple
    extrinsics: tuple
    near: float = 0.01
    far: float = 10.0

    @classmethod
    def looking_from(cls, position, euler, image_size=(480, 640), focal=450.0, **kwargs) -> "CameraSpec":
        """A camera at ``position`` (m) whose frame is the PyBullet Euler rotation ``euler`` (rad)."""
        import pybullet

        rows, cols = image_size
        rotation = np.array(pybullet.getMatrixFromQuaternion(pybullet.getQuaternionFromEuler(euler))).reshape(3, 3)
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = rotation, position
        k = ((focal, 0.0, cols / 2), (0.0, focal, rows / 2), (0.0, 0.0, 1.0))
        return cls(tuple(image_size), k, tuple(map(tuple, t)), **kwargs)


def realsense_d415_views() -> tuple[CameraSpec, ...]:
    """The three RealSense D415 views Ravens fuses (front, left, right of the workspace).

    Facts from google-research/ravens (``ravens/tasks/cameras.py``): 640x480 images, focal
    length 450 px, principal point at the image centre, positions (1, 0, 0.75),
    (0, 0.5, 0.75), (0, -0.5, 0.75) m with PyBullet Euler angles (pi/4, pi, -pi/2),
    (pi/4.5, pi, pi/4), (pi/4.5, pi, 3 pi/4).
    """
    pi = np.pi
    return (CameraSpec.looking_from((1.0, 0.0, 0.75), (pi / 4, pi, -pi / 2)),
            CameraSpec.looking_from((0.0, 0.5, 0.75), (pi / 4.5, pi, pi / 4)),
            CameraSpec.looking_from((0.0, -0.5, 0.75), (pi / 4.5, pi, 3 * pi / 4)))


class PerspectiveCamera:
    """Renders a :class:`CameraSpec`'s colour and depth images of a world (TinyRenderer).

    ``render(world) -> {"color": uint8 (rows, cols, 3), "depth": float32 (rows, cols)}``, depth
    in metres along the optical axis, as an RGB-D driver reports it. As for the heightmap
    camera, the robot and its tool are hidden and the table (which has no visual shape)
    is drawn analytically: a pixel that sees nothing sees the table plane z = 0, in
    ``TABLE_RGB``; beyond ``far`` it has no measurement (depth 0).
    """

    def __init__(self, spec: CameraSpec):
        self.spec = spec
        rows, cols = spec.image_size
        k, t = np.asarray(spec.intrinsics, dtype=np.float64), np.asarray(spec.extrinsics, dtype=np.float64)
        self.k, self.t = k, t
        n, f = spec.near, spec.far
        fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
        # OpenGL camera (y up, looking down -z) = the camera frame with y and z flipped.
        view = np.linalg.inv(t @ np.diag([1.0, -1.0, -1.0, 1.0]))
        proj = np.array([
            [2 * fx / cols, 0, 1 - 2 * cx / cols, 0],
            [0, 2 * fy / rows, 2 * cy / rows - 1, 0],
            [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0, 0, -1, 0],
        ])
        self.view, self.proj = view.T.reshape(-1).tolist(), proj.T.reshape(-1).tolist()
        r, c = np.mgrid[0:rows, 0:cols]
        rays = np.stack([(c - cx) / fx, (r - cy) / fy, np.ones_like(c, dtype=np.float64)], axis=-1)
        down = (rays @ t[:3, :3].T)[..., 2]  # world z change per metre of optical depth
        with np.errstate(divide="ignore"):
            table = np.where(down < 0, -t[2, 3] / down, 0.0)
        self._table_depth = np.where(table <= f, table, 0.0).astype(np.float32)

    def render(self, world) -> dict[str, np.ndarray]:
        p = world.p
        rows, cols = self.spec.image_size
        with _hidden(p, world.camera_hidden_ids):
            _, _, rgba, zbuf, seg = p.getCameraImage(
                cols, rows, viewMatrix=self.view, projectionMatrix=self.proj,
                renderer=p.ER_TINY_RENDERER, **LIGHT)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(rows, cols, 4)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(rows, cols)
        seg = np.asarray(seg, dtype=np.int32).reshape(rows, cols)
        n, f = self.spec.near, self.spec.far
        depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
        table = (seg < 0) | (seg == world.ground_id)
        color = rgba[..., :3].copy()
        color[table] = TABLE_RGB
        depth[table] = self._table_depth[table]
        return {"color": color, "depth": depth}
