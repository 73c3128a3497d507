"""Does a screenshot of the web viewer show a jamrec packing?

    python check_png.py SHOT.png [--quiet]

Looks at the left half of the image (the blueprint puts the spatial view
there) and requires many distinct colours plus enough pixels close to the
particle colours of crates/jamrec-view/src/lib.rs: small disks blue (66, 133, 244),
large disks orange (244, 160, 0). Exit 0 if it does, 1 if not; prints the
numbers either way (unless --quiet).
"""

from __future__ import annotations

import sys

from PIL import Image

BLUE = (66, 133, 244)
ORANGE = (244, 160, 0)
TOLERANCE = 25  # per channel: the viewer shades its disks
MIN_PIXELS = 2000  # of each particle colour (a small disk is ~1e4 px at 1600x900)
MIN_COLOURS = 500  # distinct colours in the left half


def measure(path: str) -> dict[str, int]:
    im = Image.open(path).convert("RGB")
    w, h = im.size
    left = im.crop((0, 0, w // 2, h))
    hist = left.getcolors(maxcolors=w * h)  # [(count, (r, g, b)), ...]

    def near(ref: tuple[int, int, int]) -> int:
        return sum(n for n, c in hist if all(abs(a - b) <= TOLERANCE for a, b in zip(c, ref)))

    return {"width": w, "height": h, "colours": len(hist), "blue": near(BLUE), "orange": near(ORANGE)}


def main() -> int:
    path = sys.argv[1]
    m = measure(path)
    ok = m["colours"] > MIN_COLOURS and m["blue"] >= MIN_PIXELS and m["orange"] >= MIN_PIXELS
    if "--quiet" not in sys.argv:
        print(
            f"{path}: {m['width']}x{m['height']}, left half: {m['colours']} colours (> {MIN_COLOURS}), "
            f"{m['blue']} blue px, {m['orange']} orange px (>= {MIN_PIXELS} each): {'ok' if ok else 'NOT the packing'}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
