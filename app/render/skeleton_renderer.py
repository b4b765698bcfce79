"""SkeletonRenderer: instanced capsule bones, sphere joints, ground grid, shadows, contact dots.

Works on any moderngl context (the browser's window or a standalone EGL one). Per call
of :meth:`SkeletonRenderer.draw`, all bones of all views go into one instance texture, all
joints into another and all ground marks (contact dots, key-pose rings) into a third (one upload
per kind), then each view draws its range with one call per kind (plus one for the shadow).
llvmpipe pays about 10 ns for every shaded pixel whatever the shader, so the ground is drawn as
grid-line geometry over the cleared background rather than as a plane covering half the view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import moderngl
import numpy as np

from .camera import OrbitCamera
from .shaders import load_program
from .skeleton import Skeleton, shade

BACKGROUND = (0.93, 0.94, 0.96)
GROUND = (0.86, 0.87, 0.89)
GRID_LINE = (0.62, 0.64, 0.68)
LIGHT_DIR = np.array([0.35, 0.85, 0.40]) / np.linalg.norm([0.35, 0.85, 0.40])
BONE_RADIUS = 0.018     # in skeleton heights
JOINT_RADIUS = 0.026
MARKER_RADIUS = 0.22
MARKER_WIDTH = 0.024
CONTACT_RADIUS = 0.04   # the dot on the ground under each figure's root (reads its height)
CONTACT_COLOR = (0.25, 0.26, 0.30)
CONTACT_ALPHA = 0.6
GROUND_SIDES = 8
GRID_CELL = 0.25        # minor grid spacing (skeleton heights); major lines every 4 cells
GL_SAMPLE_ALPHA_TO_COVERAGE = 0x809E


def _mat(m: np.ndarray) -> bytes:
    """Row-major numpy (4, 4) -> column-major bytes for a GLSL mat4."""
    return np.ascontiguousarray(np.asarray(m).T, np.float32).tobytes()


@dataclass
class Figure:
    """One pose to draw.

    positions: ``(joints, 3)`` drawing units (skeleton heights, ground y = 0, see skeleton.normalise).
    color: base RGB (0..1); left/right limbs are shaded from it.
    weight: radius multiplier (key poses heavier). fade: 0..1 blend towards the background
    (onion-skin ghosts). tint: optional RGB mixed in at ``tint_amount`` (matched segments).
    """

    positions: np.ndarray
    skeleton: Skeleton
    color: np.ndarray
    weight: float = 1.0
    fade: float = 0.0
    tint: np.ndarray | None = None
    tint_amount: float = 0.5
    shadow: bool = True
    contact: bool | None = None   # a dot on the ground under the root; None: when it casts a shadow
    joints: bool = True           # joint spheres; without them bones get round end caps (ghosts)


@dataclass
class View:
    """A viewport ``rect`` (x, y, w, h) in framebuffer pixels, GL convention (y from the bottom)."""

    rect: tuple[int, int, int, int]
    camera: OrbitCamera
    figures: Sequence[Figure] = field(default_factory=list)
    background: tuple[float, float, float] = BACKGROUND
    grid: bool = True
    ground_center: np.ndarray | None = None  # (x, z) of the grid centre; camera target if None
    marker: tuple[float, float] | None = None  # (x, z): a ring on the ground (current key pose)
    marker_color: tuple[float, float, float] = (0.95, 0.55, 0.05)
    ground_extent: float | None = None  # radius of the ground disc; None: from the camera distance


def _uniform(prog: moderngl.Program, name: str) -> moderngl.Uniform:
    """``prog[name]`` as the uniform it is (moderngl types the lookup as any program member)."""
    member = prog[name]
    assert isinstance(member, moderngl.Uniform), f"{name} is not a uniform"
    return member


class _InstanceTexture:
    """RGBA32F texture, 3 texels wide, one row per instance; grows by doubling."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx, self.rows = ctx, 1
        self.tex = self._texture()

    def _texture(self) -> moderngl.Texture:
        tex = self.ctx.texture((3, self.rows), 4, dtype="f4")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex

    def upload(self, data: np.ndarray) -> None:
        n = max(len(data), 1)
        if n > self.rows:
            self.tex.release()
            self.rows = 1 << (n - 1).bit_length()
            self.tex = self._texture()
        if len(data):
            self.tex.write(np.ascontiguousarray(data, np.float32), viewport=(0, 0, 3, len(data)))


class SkeletonRenderer:
    """Draws :class:`View` lists into the currently bound framebuffer of ``ctx``."""

    def __init__(self, ctx: moderngl.Context, shader_dir=None):
        self.ctx = ctx
        self.figure_prog = load_program(ctx, "figure.vert", "figure.frag", shader_dir)
        self.shadow_prog = load_program(ctx, "shadow.vert", "shadow.frag", shader_dir)
        self.grid_prog = load_program(ctx, "grid.vert", "grid.frag", shader_dir)
        self.background_prog = load_program(ctx, "background.vert", "background.frag", shader_dir)
        strip = np.array([[0, -1], [0, 1], [1, -1], [1, 1]], np.float32)   # impostor quad corners
        self._strip_vbo = ctx.buffer(strip.tobytes())
        self.figure_vao = ctx.vertex_array(self.figure_prog, [(self._strip_vbo, "2f", "in_corner")])
        self.shadow_vao = ctx.vertex_array(self.shadow_prog, [(self._strip_vbo, "2f", "in_corner")])
        quad = np.array([[-1, -1], [1, -1], [1, 1], [-1, -1], [1, 1], [-1, 1]], np.float32)
        self._quad_vbo = ctx.buffer(quad.tobytes())
        self.background_vao = ctx.vertex_array(self.background_prog, [(self._quad_vbo, "2f", "in_corner")])
        # The ground: a polygon around the disc where the grid shows (it has faded to the background
        # at the rim; a square would shade its corners' pure background too), as a zigzag strip:
        # llvmpipe pays for a triangle's bounding box, so fat triangles, not a fan of slivers.
        a = 2 * np.pi * (np.arange(GROUND_SIDES) + 0.5) / GROUND_SIDES
        rim = np.c_[np.cos(a), np.sin(a)] / np.cos(np.pi / GROUND_SIDES)   # circumscribes the disc
        order = [0]
        for i in range(1, GROUND_SIDES // 2 + 1):
            order += [i, GROUND_SIDES - i] if i != GROUND_SIDES - i else [i]
        zig = rim[order]
        tris = np.concatenate([zig[i:i + 3] for i in range(len(zig) - 2)]).astype(np.float32)
        self._ground_vbo = ctx.buffer(tris.tobytes())
        self.grid_vao = ctx.vertex_array(self.grid_prog, [(self._ground_vbo, "2f", "in_corner")])
        self.decal_prog = load_program(ctx, "decal.vert", "decal.frag", shader_dir)
        self.decal_vao = ctx.vertex_array(self.decal_prog, [(self._strip_vbo, "2f", "in_corner")])
        self._bones = _InstanceTexture(ctx)
        self._joints = _InstanceTexture(ctx)
        self._decals = _InstanceTexture(ctx)

    # --- instance data -----------------------------------------------------------------
    @staticmethod
    def instances(figures: Sequence[Figure], background) -> tuple[np.ndarray, np.ndarray]:
        """Bone rows ``(nb, 12)`` and joint rows ``(nj, 12)``: p0, r, p1, 0, rgb, 0."""
        bones, joints = [], []
        bg = np.asarray(background, float)
        for f in figures:
            sk, pos = f.skeleton, np.asarray(f.positions, np.float32)
            color = np.asarray(f.color, float)
            if f.tint is not None:
                color = color * (1 - f.tint_amount) + np.asarray(f.tint, float) * f.tint_amount
            b, j = sk.bones, (sk.joints if f.joints else sk.joints[:0])
            bc = shade(color, sk.side[b[:, 0]])
            jc = shade(color * 0.85, sk.side[j])
            if f.fade:
                bc = bc * (1 - f.fade) + bg * f.fade
                jc = jc * (1 - f.fade) + bg * f.fade
            nb, nj = len(b), len(j)
            rows = np.zeros((nb, 12), np.float32)
            rows[:, 0:3], rows[:, 3] = pos[b[:, 0]], BONE_RADIUS * f.weight
            rows[:, 4:7], rows[:, 8:11] = pos[b[:, 1]], bc
            rows[:, 7] = 1.0 if f.joints else 0.0   # 1: ends inside joint spheres, no caps to draw
            bones.append(rows)
            rows = np.zeros((nj, 12), np.float32)
            rows[:, 0:3] = rows[:, 4:7] = pos[j]
            rows[:, 3], rows[:, 8:11] = JOINT_RADIUS * f.weight, jc
            joints.append(rows)
        empty = np.zeros((0, 12), np.float32)
        return (np.concatenate(bones) if bones else empty, np.concatenate(joints) if joints else empty)

    @staticmethod
    def decals(view: View) -> np.ndarray:
        """Ground-mark rows ``(n, 12)`` of one view: (x, 0, z, outer r), (inner r, 0, 0, 0),
        (rgb, alpha): a contact dot under each figure's root, then the key-pose ring if any."""
        rows: list[tuple[float, ...]] = []
        for f in view.figures:
            if f.shadow if f.contact is None else f.contact:
                x, _, z = np.asarray(f.positions[f.skeleton.root], float)
                r = CONTACT_RADIUS * f.weight
                rows.append((x, 0, z, r, 0, 0, 0, 0, *CONTACT_COLOR, CONTACT_ALPHA * (1 - f.fade)))
        if view.marker is not None:
            mx, mz = (float(c) for c in view.marker)
            rows.append((mx, 0, mz, MARKER_RADIUS + MARKER_WIDTH / 2, MARKER_RADIUS - MARKER_WIDTH / 2, 0, 0, 0,
                         *view.marker_color, 1.0))
        return np.asarray(rows, np.float32).reshape(-1, 12)

    # --- drawing -----------------------------------------------------------------------
    def draw(self, views: Sequence[View], framebuffer: moderngl.Framebuffer | None = None, *,
             clear: bool = True, msaa: bool | None = None) -> None:
        """Draw each view inside its own rect of ``framebuffer`` (default: the bound one).

        ``clear=True`` clears the whole framebuffer once to the first view's background (a fast
        full clear). ``clear=False`` leaves pixels outside the views alone (a window with other
        content) and paints each view's background and depth with a quad instead.
        ``msaa``: whether the framebuffer is multisampled (edge coverage via alpha-to-coverage);
        None detects it from the colour attachment.
        """
        ctx = self.ctx
        fbo = framebuffer or ctx.fbo
        fbo.use()
        if clear:
            fbo.viewport = (0, 0, *fbo.size)
            fbo.clear(*(views[0].background if views else BACKGROUND), 1.0, depth=1.0)
        per_view, bone_rows, joint_rows, decal_rows = [], [], [], []
        nb = nj = nd = 0
        for v in views:
            # Shadow-casting figures first: their bones are then the prefix the shadow pass draws.
            figs = sorted(v.figures, key=lambda f: not f.shadow)
            b, j = self.instances(figs, v.background)
            n_shadow = sum(len(f.skeleton.bones) for f in figs if f.shadow)
            d = self.decals(v) if v.grid else np.zeros((0, 12), np.float32)
            per_view.append((nb, len(b), n_shadow, nj, len(j), nd, len(d)))
            bone_rows.append(b)
            joint_rows.append(j)
            decal_rows.append(d)
            nb += len(b)
            nj += len(j)
            nd += len(d)
        # One upload per kind for all views of this frame.
        self._bones.upload(np.concatenate(bone_rows) if bone_rows else np.zeros((0, 12)))
        self._joints.upload(np.concatenate(joint_rows) if joint_rows else np.zeros((0, 12)))
        self._decals.upload(np.concatenate(decal_rows) if decal_rows else np.zeros((0, 12)))

        if msaa is None:
            att = fbo.color_attachments
            msaa = bool(att) and getattr(att[0], "samples", 0) > 1
        prog, shadow = self.figure_prog, self.shadow_prog
        _uniform(prog, "u_instances").value = _uniform(shadow, "u_instances").value = 0
        _uniform(prog, "u_msaa").value = _uniform(shadow, "u_msaa").value = msaa
        _uniform(shadow, "u_light_dir").value = tuple(LIGHT_DIR)
        _uniform(shadow, "u_ground").value = 0.0
        _uniform(shadow, "u_shadow_color").value = tuple(np.asarray(GROUND) * 0.55)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)
        if msaa:
            ctx.enable_direct(GL_SAMPLE_ALPHA_TO_COVERAGE)   # impostor edges -> sample coverage
        for v, (b0, bn, sn, j0, jn, d0, dn) in zip(views, per_view):
            x, y, w, h = (int(t) for t in v.rect)
            fbo.viewport = (x, y, w, h)
            aspect = w / max(h, 1)
            cam = v.camera
            view, proj = cam.view(), cam.projection(aspect)
            vp = proj @ view
            if not clear or tuple(v.background) != tuple(views[0].background):
                ctx.depth_func = "1"        # overwrite colour and depth of this rect
                _uniform(self.background_prog, "u_background").value = tuple(v.background)
                self.background_vao.render(moderngl.TRIANGLES)
            ctx.depth_func = "<="
            if v.grid:
                # The ground lies under everything: no depth test or write.
                ctx.disable(moderngl.DEPTH_TEST)
                self._draw_ground(v, vp)
                ctx.enable(moderngl.DEPTH_TEST)
            if sn:
                # Shadow: bones flattened on the ground, no depth test, MIN blend so that
                # overlapping pieces stay one shade.
                ctx.disable(moderngl.DEPTH_TEST)
                ctx.enable(moderngl.BLEND)
                ctx.blend_equation = moderngl.MIN  # type: ignore[assignment]  # one int sets both (moderngl docs)
                _uniform(shadow, "u_view_proj").write(_mat(vp))
                _uniform(shadow, "u_base").value = b0
                self._bones.tex.use(0)
                self.shadow_vao.render(moderngl.TRIANGLE_STRIP, instances=sn)
                ctx.blend_equation = moderngl.FUNC_ADD  # type: ignore[assignment]  # as above
                ctx.disable(moderngl.BLEND)
                ctx.enable(moderngl.DEPTH_TEST)
            if dn:
                # Contact dots and the key-pose ring, over the shadow, under the figures.
                ctx.disable(moderngl.DEPTH_TEST)
                ctx.enable(moderngl.BLEND)
                ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
                _uniform(self.decal_prog, "u_view_proj").write(_mat(vp))
                _uniform(self.decal_prog, "u_base").value = d0
                self._decals.tex.use(0)
                self.decal_vao.render(moderngl.TRIANGLE_STRIP, instances=dn)
                ctx.disable(moderngl.BLEND)
                ctx.enable(moderngl.DEPTH_TEST)
            if bn or jn:
                _uniform(prog, "u_view").write(_mat(view))
                _uniform(prog, "u_proj").write(_mat(proj))
                _uniform(prog, "u_aspect").value = aspect
                _uniform(prog, "u_near").value = cam.near
                _uniform(prog, "u_light_view").value = tuple(view[:3, :3] @ LIGHT_DIR)
                _uniform(prog, "u_pixel").value = 2 * math.tan(cam.fov_y / 2) / max(h, 1)
                _uniform(prog, "u_pixel_q").value = 2.0 / max(h, 1)
            if bn:
                _uniform(prog, "u_base").value = b0
                self._bones.tex.use(0)
                self.figure_vao.render(moderngl.TRIANGLE_STRIP, instances=bn)
            if jn:
                _uniform(prog, "u_base").value = j0
                self._joints.tex.use(0)
                self.figure_vao.render(moderngl.TRIANGLE_STRIP, instances=jn)
        if msaa:
            ctx.disable_direct(GL_SAMPLE_ALPHA_TO_COVERAGE)
        fbo.viewport = (0, 0, *fbo.size)
        ctx.depth_func = "<"

    def _draw_ground(self, v: View, vp: np.ndarray) -> None:
        g = self.grid_prog
        center = v.ground_center if v.ground_center is not None else np.asarray(v.camera.target)[[0, 2]]
        _uniform(g, "u_view_proj").write(_mat(vp))
        _uniform(g, "u_center").value = (float(center[0]), float(center[1]))
        _uniform(g, "u_extent").value = float(v.ground_extent if v.ground_extent else max(2.5, v.camera.distance * 1.5))
        _uniform(g, "u_ground").value = 0.0
        _uniform(g, "u_cell").value = GRID_CELL
        _uniform(g, "u_ground_color").value = GROUND
        _uniform(g, "u_line_color").value = GRID_LINE
        _uniform(g, "u_background").value = tuple(v.background)
        self.grid_vao.render(moderngl.TRIANGLES)
