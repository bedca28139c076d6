"""The factors of :mod:`radioguide.sim.degrade`, one function each, on linear RGB images.

Images are (H, W, 3) float32 linear RGB (1.0: the sensor's white); every function returns a new
image. Where a factor acts on the printed strip it finds the strip's pixels from the view's
depth and the true probe pose (:class:`ProbeGeometry`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.sim import kernels
from radioguide.utils.deblur import line_kernel

__all__ = ["ProbeGeometry", "colour_cast", "defocus", "exposure", "fluid", "fluid_cover", "glare",
           "haze", "instrument", "jaws", "jaws_cover", "jpeg", "motion_blur", "noise", "paper",
           "print_blur", "replace_tissue", "to_linear", "to_srgb"]

Image = NDArray[np.float32]
_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)
_GAMMA = 2.2


def to_linear(rgb: NDArray[np.uint8]) -> Image:
    """uint8 sRGB-like (gamma 2.2) to linear float32."""
    return np.power(rgb.astype(np.float32) / 255.0, _GAMMA)


def to_srgb(image: Image) -> NDArray[np.uint8]:
    """Linear float32 to uint8 (clipped at the sensor's white)."""
    return np.round(255.0 * np.power(np.clip(image, 0.0, 1.0), 1.0 / _GAMMA)).astype(np.uint8)


@dataclass(frozen=True)
class ProbeGeometry:
    """The probe's pixels in one view and what the strip needs of them.

    Attributes:
        probe: (H, W) pixels of the probe, cable and grasper.
        marker: (H, W) pixels of the printed strip.
        facing: (H, W) cosine between the body's normal and the direction to the lens (0 off
            the body): where the light at the lens is reflected back.
        along_mm: (H, W) distance from the probe's front face along its axis, mm (NaN off
            the body).
        depth_mm: Median depth of the strip's pixels, mm (NaN: no strip in view).
        focal_px: The camera's focal length, px.
        white: Linear level of the strip's white paper in this view (95th percentile of the
            strip's luminance; 0 without a strip).
    """

    probe: NDArray[np.bool_]
    marker: NDArray[np.bool_]
    facing: NDArray[np.float32]
    along_mm: NDArray[np.float32]
    depth_mm: float
    focal_px: float
    white: float

    @classmethod
    def of(cls, depth: NDArray[np.float32], part: NDArray[np.uint8], camera: PinholeCamera,
           T_cam_probe: NDArray[np.float64], radius_mm: float, span_mm: tuple[float, float],
           image: Image | None = None) -> ProbeGeometry:
        """From a view's depth (mm), part labels and the probe's true pose.

        Args:
            depth: (H, W) depth along the optical axis, mm.
            part: (H, W) part labels (:mod:`radioguide.sim.kernels`).
            camera: The view's camera.
            T_cam_probe: (4, 4) the probe in this camera.
            radius_mm: The probe's radius.
            span_mm: The strip's ``(near, far)`` distance from the front face, mm.
            image: The view's linear image (for the strip's white level).
        """
        body = part == kernels.PART_PROBE_BODY
        probe = np.isin(part, (kernels.PART_PROBE_BODY, kernels.PART_PROBE_FACE,
                               kernels.PART_CABLE, kernels.PART_GRASPER))
        facing = np.zeros(part.shape, np.float32)
        along = np.full(part.shape, np.nan, np.float32)
        vs, us = np.nonzero(body)
        if len(vs):
            rays = camera.pixel_rays()[vs, us]
            p = rays * depth[vs, us, None]
            R, t = T_cam_probe[:3, :3], T_cam_probe[:3, 3]
            q = (p - t) @ R  # probe frame
            radial = np.column_stack([q[:, 0], q[:, 1], np.zeros(len(q))])
            radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
            n = radial @ R.T
            v = -p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-9)
            facing[vs, us] = np.clip(np.einsum("ij,ij->i", n, v), 0.0, 1.0)
            along[vs, us] = -q[:, 2]
        with np.errstate(invalid="ignore"):
            marker = body & (along >= span_mm[0]) & (along <= span_mm[1])
        white = 0.0
        if image is not None and marker.any():
            white = float(np.percentile(image[marker] @ _LUMA, 95))
        z = float(np.median(depth[marker])) if marker.any() else math.nan
        return cls(probe, marker, facing, along, z, float(camera.K[0, 0]), white)


def _smooth_field(shape: tuple[int, int], cells: int, rng: np.random.Generator) -> Image:
    """A smooth random field in [0, 1] varying over ``cells`` cells across the image."""
    h, w = shape
    coarse = rng.random((max(2, cells * h // max(w, 1)), cells)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC).clip(0.0, 1.0)


def replace_tissue(image: Image, part: NDArray[np.uint8], background: Image) -> Image:
    """The tissue (and empty) pixels taken from a user's background image."""
    out = image.copy()
    tissue = np.isin(part, (kernels.PART_TISSUE, kernels.PART_NONE))
    out[tissue] = background[tissue]
    return out


def _on(mask: NDArray[np.bool_], image: Image, changed: Image) -> Image:
    out = image.copy()
    out[mask] = changed[mask]
    return out


def paper(image: Image, geo: ProbeGeometry, s: float) -> Image:
    """Off-white, slightly yellow paper and grey ink: less contrast on the strip."""
    if not geo.marker.any():
        return image
    sigma = max(2.0, 0.8 * geo.focal_px / max(geo.depth_mm, 1.0))  # ~ a feature's pitch
    local = cv2.GaussianBlur(image, (0, 0), sigma)
    flat = local + (image - local) * (1.0 - 0.4 * s)
    tint = np.array([1.0, 1.0 - 0.05 * s, 1.0 - 0.16 * s], np.float32)
    return _on(geo.marker, image, flat * tint)


def print_blur(image: Image, geo: ProbeGeometry, camera: PinholeCamera, s: float) -> Image:
    """The printer's blur on the strip: 0.08-0.25 mm (Gaussian sigma) on the paper."""
    if not geo.marker.any():
        return image
    sigma_px = 0.25 * s * geo.focal_px / max(geo.depth_mm, 1.0)
    if sigma_px < 0.2:
        return image
    return _on(geo.marker, image, cv2.GaussianBlur(image, (0, 0), sigma_px))


def glare(image: Image, geo: ProbeGeometry, s: float) -> Image:
    """A laminated print's specular lobe where the strip faces the light at the lens.

    Blinn-Phong with the light at the lens (half vector = view direction), shininess 20 (a
    glossy laminate: a band about a quarter of the probe's width); its
    peak is 0.6, 1.8 and 3 times the paper's white at mild, moderate and severe: at moderate
    and above the features under it saturate.
    """
    if not geo.marker.any():
        return image
    peak = (0.6 + 3.6 * max(0.0, s - 1.0 / 3.0)) if s >= 1.0 / 3.0 else 1.8 * s
    lobe = np.power(geo.facing, 20.0) * (peak * max(geo.white, 0.05))
    return _on(geo.marker, image, (image + lobe[..., None]).astype(np.float32))


def _blob(mask: NDArray[np.bool_], area_px: float, rng: np.random.Generator
          ) -> NDArray[np.float32]:
    """A soft, irregular blob of about ``area_px`` pixels centred on a random mask pixel."""
    vs, us = np.nonzero(mask)
    k = int(rng.integers(len(vs)))
    r = math.sqrt(area_px / math.pi)
    h, w = mask.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    dist = np.hypot(xx - us[k], yy - vs[k]) / max(r, 1.0)
    wobble = _smooth_field((h, w), max(4, int(w / max(r, 1.0))), rng)
    inside = (dist < 0.7 + 0.6 * wobble).astype(np.float32)
    return cv2.GaussianBlur(inside, (0, 0), max(0.8, 0.15 * r))


def fluid_cover(geo: ProbeGeometry, s: float, rng: np.random.Generator) -> Image:
    """(H, W) opacity of blood over part of the strip: 8-25 % of its area."""
    if not geo.marker.any():
        return np.zeros(geo.probe.shape, np.float32)
    alpha = _blob(geo.marker, 0.25 * s * float(geo.marker.sum()), rng)
    return (0.9 * alpha * (cv2.dilate(geo.probe.astype(np.uint8), np.ones((3, 3), np.uint8))
                           > 0)).astype(np.float32)


def fluid(image: Image, geo: ProbeGeometry, cover: Image) -> Image:
    """Blood laid over the strip with the opacity ``cover``: dark red with a wet sheen."""
    white = max(geo.white, 0.05)
    shade = (0.2 + 0.8 * geo.facing)[..., None]
    blood = np.array([0.30, 0.018, 0.012], np.float32) * white * shade
    blood = blood + (0.5 * white * np.power(geo.facing, 40.0))[..., None]
    a = cover[..., None]
    return (image * (1.0 - a) + blood * a).astype(np.float32)


def jaws_cover(geo: ProbeGeometry, s: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    """(H, W) where a grasper's jaws lie across the strip: a band 2.3-7 mm wide over it."""
    if not geo.marker.any():
        return np.zeros(geo.probe.shape, bool)
    along = geo.along_mm[geo.marker]
    width = 7.0 * s
    z0 = float(rng.uniform(along.min(), max(along.min(), along.max() - width)))
    with np.errstate(invalid="ignore"):
        band = geo.probe & (geo.along_mm >= z0) & (geo.along_mm <= z0 + width)
    grow = _jaw_thickness_px(geo)
    return cv2.dilate(band.astype(np.uint8), cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))) > 0


def _jaw_thickness_px(geo: ProbeGeometry) -> int:
    return max(1, round(1.2 * geo.focal_px / max(geo.depth_mm, 1.0)))


def jaws(image: Image, geo: ProbeGeometry, band: NDArray[np.bool_]) -> Image:
    """The grasper's metal jaws drawn over ``band`` (from :func:`jaws_cover`)."""
    if not band.any():
        return image
    grow = _jaw_thickness_px(geo)
    facing = cv2.dilate(geo.facing, np.ones((2 * grow + 1,) * 2, np.uint8))
    white = max(geo.white, 0.05)
    metal = (np.array([0.30, 0.30, 0.32], np.float32) * white
             * (0.25 + 0.75 * facing)[..., None]
             + (0.8 * white * np.power(facing, 30.0))[..., None])
    return _on(band, image, metal.astype(np.float32))


def instrument(image: Image, part: NDArray[np.uint8], s: float, rng: np.random.Generator
               ) -> Image:
    """A second instrument's black shaft behind the probe, from the image's border.

    Its width is ``4 + 6 s`` % of the image width (6-10 % mild to severe); it passes within
    a third of the image of the probe's pixels.
    """
    h, w = part.shape
    probe = part != kernels.PART_TISSUE
    probe &= part != kernels.PART_NONE
    vs, us = np.nonzero(probe)
    centre = (np.array([us.mean(), vs.mean()]) if len(vs) else np.array([w / 2, h / 2]))
    through = centre + rng.uniform(-w / 6, w / 6, 2)
    angle = rng.uniform(0, math.pi)
    d = np.array([math.cos(angle), math.sin(angle)])
    half = 0.5 * (0.04 + 0.06 * s) * w
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    across = (xx - through[0]) * -d[1] + (yy - through[1]) * d[0]
    along = (xx - through[0]) * d[0] + (yy - through[1]) * d[1]
    ends = along < rng.uniform(0.0, 0.25) * w  # it ends in the image (its tip)
    shaft = (np.abs(across) <= half) & ends & ~probe
    x = across / half  # -1..1 across the shaft
    tissue = float(np.median(image[~probe] @ _LUMA)) if (~probe).any() else 0.2
    shade = tissue * (0.12 + 0.9 * np.exp(-((x - 0.35) / 0.18) ** 2))
    metal = np.repeat(shade[..., None], 3, axis=2).astype(np.float32)
    return _on(shaft, image, metal)


def haze(image: Image, s: float, rng: np.random.Generator) -> Image:
    """Surgical smoke: light scattered back over the view, up to 45 % opaque, patchy."""
    h, w = image.shape[:2]
    amount = (0.45 * s * (0.6 + 0.4 * _smooth_field((h, w), 5, rng)))[..., None]
    air = min(0.9, 2.5 * float(np.median(image @ _LUMA)))
    return (image * (1.0 - amount) + air * amount).astype(np.float32)


def _disc(radius: float) -> NDArray[np.float32]:
    r = max(0.5, radius)
    n = int(math.ceil(r))
    yy, xx = np.mgrid[-n:n + 1, -n:n + 1]
    k = np.clip(r + 0.5 - np.hypot(xx, yy), 0.0, 1.0).astype(np.float32)
    return k / k.sum()


def defocus(image: Image, depth: NDArray[np.float32], part: NDArray[np.uint8],
            camera: PinholeCamera, s: float) -> Image:
    """Depth of field focused on the tissue: blur circles growing with ``|1 - z_f / z|``.

    The blur circle's diameter is ``0.02 s W |1 - z_f/z|`` px (W the image width, ``z_f`` the
    tissue's median depth): a probe at half the tissue's distance is blurred over 4, 9 and
    13 px at mild, moderate and severe on a 640 px wide image. Layered: each pixel takes the
    image blurred at the two nearest of a few radii, blended (edges of a blurred foreground do
    not spread over the background, as they would through a real lens).
    """
    tissue = depth[(part == kernels.PART_TISSUE) & (depth > 0)]
    z_f = float(np.median(tissue)) if tissue.size else float(np.median(depth[depth > 0]))
    z = np.where(depth > 0, depth, 2.0 * z_f)
    radius = 0.5 * 0.02 * s * camera.width * np.abs(1.0 - z_f / np.maximum(z, 1e-3))
    levels = [0.0, 0.75, 1.5, 2.5, 4.0, 6.0, 9.0, 13.0, 19.0]
    radius = np.clip(radius, 0.0, levels[-1]).astype(np.float32)
    out = np.zeros_like(image)
    for lo, hi in zip(levels[:-1], levels[1:], strict=True):
        sel = (radius >= lo) & (radius <= hi)
        if not sel.any():
            continue
        a = image if lo == 0.0 else cv2.filter2D(image, -1, _disc(lo))
        b = cv2.filter2D(image, -1, _disc(hi))
        t = ((radius - lo) / (hi - lo))[..., None]
        blend = a * (1.0 - t) + b * t
        out[sel] = blend[sel]
    return out


def motion_blur(image: Image, geo: ProbeGeometry, s: float, rng: np.random.Generator) -> Image:
    """The probe's streak, ``1.8 s`` mm of its motion, over a slight camera shake.

    0.6, 1.2 and 1.8 mm at mild, moderate and severe: a probe moving 50, 100 and 150 mm/s during
    a 12 ms exposure. In the image the streak is that length at the strip's depth
    (``1.8 s f / z`` px: 11 px at moderate 100 mm from a lens of f = 914 px, 5.5 px at 200 mm),
    so it is the same share of the marker's features at every distance. Without a strip in
    view the streak is taken at 100 mm. The moving probe is composited over the background it
    uncovers (filled in from around it): ``blur(probe) + (1 - blur(mask)) background``. The
    camera's shake, a quarter of the streak at 100 mm, blurs the whole view.
    """
    at_100 = 1.8 * s * geo.focal_px / 100.0
    depth = geo.depth_mm if math.isfinite(geo.depth_mm) and geo.depth_mm > 0 else 100.0
    length = 1.8 * s * geo.focal_px / depth
    out = image
    if geo.probe.any() and length >= 1.0:
        k = line_kernel(length, rng.uniform(0, math.pi))
        m = geo.probe.astype(np.float32)
        spread = max(3.0, 2.0 * length)
        fill_w = cv2.GaussianBlur(1.0 - m, (0, 0), spread)
        fill = cv2.GaussianBlur(image * (1.0 - m)[..., None], (0, 0), spread)
        background = np.where(m[..., None] > 0, fill / np.maximum(fill_w, 1e-6)[..., None],
                              image)
        fg = cv2.filter2D(image * m[..., None], -1, k)
        alpha = cv2.filter2D(m, -1, k)[..., None]
        out = (fg + (1.0 - alpha) * background).astype(np.float32)
    shake = 0.25 * at_100
    if shake >= 1.0:
        out = cv2.filter2D(out, -1, line_kernel(shake, rng.uniform(0, math.pi)))
    return out


def exposure(image: Image, s: float, rng: np.random.Generator) -> Image:
    """Auto-exposure off by 1.5 s EV, over or under (seeded)."""
    return image * np.float32(2.0 ** (1.5 * s * float(rng.choice([-1.0, 1.0]))))


def colour_cast(image: Image, s: float, rng: np.random.Generator) -> Image:
    """A white-balance error: red and blue gains off by up to 35 % s (green kept)."""
    u = rng.uniform(0.5, 1.0, 2) * rng.choice([-1.0, 1.0], 2)
    gains = np.array([math.exp(0.35 * s * u[0]), 1.0, math.exp(0.35 * s * u[1])], np.float32)
    return image * gains


def noise(image: Image, s: float, rng: np.random.Generator) -> Image:
    """Low-light sensor noise: Poisson shot noise and Gaussian read noise.

    A full well of ``4000 / (1 + 15 s)`` electrons at white (667, 364 and 250 at mild, moderate
    and severe) and ``2 + 8 s`` electrons of read noise.
    """
    well = 4000.0 / (1.0 + 15.0 * s)
    electrons = np.clip(image, 0.0, 1.0) * well
    noisy = rng.poisson(electrons).astype(np.float32) + rng.normal(0.0, 2.0 + 8.0 * s,
                                                                    image.shape)
    return (noisy / well).astype(np.float32)


def jpeg(rgb: NDArray[np.uint8], s: float) -> NDArray[np.uint8]:
    """JPEG at quality ``95 - 80 s`` (68, 42 and 15 at mild, moderate and severe)."""
    quality = int(round(95 - 80 * s))
    ok, buf = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
