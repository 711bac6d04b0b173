"""Draw the phone app's icons (a green target circle on the header colour) with Pillow.

    python scripts/make_app_icons.py        # writes src/hrieval/server/static/app/icons/*.png

The PNGs are committed; run this only to change them.
"""

from __future__ import annotations

from pathlib import Path

from PIL import Image, ImageDraw

OUT = Path(__file__).resolve().parents[1] / "src/hrieval/server/static/app/icons"
BACKGROUND = (16, 48, 59)  # --header
TARGET = (31, 157, 76)  # a brighter green than --target: no text on it
RING = (14, 94, 43)  # --target-ring
HALO = (31, 157, 76, 90)


def icon(size: int, *, maskable: bool = False) -> Image.Image:
    """A square icon; a maskable one keeps the drawing inside the 80 % safe zone and fills the corners."""
    scale = 4  # draw large, then downsample: smooth edges without an anti-aliasing API
    big = size * scale
    img = Image.new("RGBA", (big, big), (0, 0, 0, 0))
    draw = ImageDraw.Draw(img)
    if maskable:
        draw.rectangle((0, 0, big, big), fill=BACKGROUND)
    else:
        draw.rounded_rectangle((0, 0, big - 1, big - 1), radius=big // 5, fill=BACKGROUND)
    c = big / 2
    outer = big * (0.30 if maskable else 0.38)
    for radius, fill in ((outer * 1.12, HALO), (outer, RING), (outer * 0.86, TARGET), (outer * 0.34, RING)):
        draw.ellipse((c - radius, c - radius, c + radius, c + radius), fill=fill)
    inner = outer * 0.22
    draw.ellipse((c - inner, c - inner, c + inner, c + inner), fill=(240, 250, 243))
    small = img.resize((size, size), Image.LANCZOS)
    return small.quantize(colors=64, method=Image.Quantize.FASTOCTREE)  # a few kB instead of tens


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for size in (180, 192, 512):
        icon(size).save(OUT / f"icon-{size}.png", optimize=True)
    icon(512, maskable=True).save(OUT / "icon-maskable-512.png", optimize=True)


if __name__ == "__main__":
    main()
