"""Does a screenshot of the web viewer show a jamrec packing, periodic in its
frame, beside the series of the whole run?

    python check_png.py SHOT.png [--quiet]

The colours are those of crates/jamrec-view/src/{scene,blueprint}.rs.

1. The packing: the left half of the image holds many distinct colours and
   enough pixels of the particle colours (small disks blue (66, 133, 244),
   large disks orange (244, 160, 0)).
2. The frame: the outline of the cell (40, 40, 40), drawn over everything,
   is found as two long vertical and two long horizontal runs of its colour.
3. Periodicity in the frame. With the outline's edges at pixel columns
   x0 < x1 and rows y0 < y1, a periodic picture f has f(x0 + d, y) =
   f(x0 + d + P, y) with P = x1 - x0: the strip just inside the left edge
   is the strip just past the right edge (drawn by the disks and contacts
   that cross it), and likewise inside the right edge against past the
   left, inside the top against past the bottom, inside the bottom against
   past the top. The strips are the STRIP px columns (rows) just clear of
   the outline and its antialiased rim. Pixels are compared by class (hue,
   saturation and value: background, outline, rattler grey, contact red,
   orange, arrow green, blue, other), which the viewer's shading of its
   disks leaves alone; the period is taken as the best of P - 1, P, P + 1,
   since the outline, a line a pixel wide, is snapped to the pixel grid
   while the disks are not.

   The tolerance. What may differ in a periodic picture: (a) the
   antialiased rims of disks and contacts that cross a strip, about 1 px of
   strip length per crossing and strip column, and an edge of L ~ 6.7 small
   diameters (N = 32) meets ~ 2 L / <sigma> ~ 11 rims and ~ 5 contacts, so
   ~ 16 px of ~ 400: 4 %; (b) a disk whose rim lies within the strip's
   distance (~ 0.05 sigma here) of an edge without crossing it: it shows
   inside the edge, but its image past the opposite edge reaches into no
   cell and is not drawn, a chord of up to ~ 2 sqrt(2 r d) ~ 0.5 sigma of
   the strip (~ 30 px, 7 %) for each such disk, which a strip meets rarely.
   Hence MAX_MISMATCH = 12 %. Measured: 1-9 % on the pictures of this view;
   62-95 % on pictures of the view before it drew the images (disks overhang
   one edge while the other shows a gap, and little is drawn past an edge),
   and 77-82 % for the control printed beside the four numbers (the left
   strip against the strip half a box away, which a periodic picture has no
   reason to match). The strips must also be mostly covered (a dense
   packing covers ~ 84 % of any line): a blank strip would match trivially.

   The recording is a compression (strain 0). For a sheared cell the rows
   past the top and bottom edges match shifted by gamma L in x, which this
   check does not apply.
4. The series: each panel's line colour (the blueprint's SERIES) is on the
   right part of the image with at least MIN_LINE_PIXELS pixels, in
   particular log10 lambda_min's (pink, 227, 119, 194); and at least one
   contact change is marked (point green (0, 158, 115), jump vermillion
   (213, 94, 0)).

Exit 0 if all hold, 1 if not; prints the numbers either way (unless --quiet).
"""

from __future__ import annotations

import colorsys
import sys

from PIL import Image

BLUE = (66, 133, 244)
ORANGE = (244, 160, 0)
FRAME = (40, 40, 40)
SERIES = {
    "log10_P": (31, 119, 180),
    "phi": (23, 190, 207),
    "G": (148, 103, 189),
    "B": (140, 86, 75),
    "excess_contacts": (188, 189, 34),
    "log10_lambda_min": (227, 119, 194),
}
MARKERS = {"point change": (0, 158, 115), "jump change": (213, 94, 0)}

TOLERANCE = 25  # per channel: the viewer shades its disks
MIN_PIXELS = 2000  # of each particle colour (a small disk is ~1e4 px at 1600x900)
MIN_COLOURS = 500  # distinct colours in the left half
FRAME_TOLERANCE = 30  # per channel, for the outline
MIN_RUN = 150  # px: the outline's edges are runs at least this long
INSET = 1  # px past the outline's antialiased rim
STRIP = 2  # px: columns (rows) compared along each edge
MAX_MISMATCH = 0.12  # fraction of strip pixels of a different class (see above)
MIN_COVERED = 0.5  # fraction of strip pixels that are not background
LINE_TOLERANCE = 20  # per channel, for the series' colours
MIN_LINE_PIXELS = 150  # of each series' line colour (the legend's dot is ~30)
MIN_MARKER_PIXELS = 10  # of the change markers together


def near(c: tuple[int, int, int], ref: tuple[int, int, int], tol: int) -> bool:
    return all(abs(a - b) <= tol for a, b in zip(c, ref))


def classify(c: tuple[int, int, int]) -> str:
    """A pixel's class by hue, saturation and value, which the viewer's
    shading of its disks (darker towards the rim) leaves alone."""
    h, s, v = colorsys.rgb_to_hsv(*(x / 255 for x in c))
    hue = 360 * h
    if s < 0.15:
        return "background" if v > 0.85 else "frame" if v < 0.3 else "rattler"
    if v < 0.25:
        return "other"
    if hue < 12 or hue >= 340:
        return "contact"
    if 25 <= hue < 55:
        return "orange"
    if 90 <= hue < 170:
        return "arrow"
    if 195 <= hue < 245:
        return "blue"
    return "other"


def longest_run(flags: list[bool]) -> int:
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def bands(indices: list[int]) -> list[list[int]]:
    """Consecutive indices grouped."""
    out: list[list[int]] = []
    for k in indices:
        if out and k == out[-1][-1] + 1:
            out[-1].append(k)
        else:
            out.append([k])
    return out


def find_frame(im: Image.Image, frame: tuple[int, int, int] = FRAME, min_run: int = MIN_RUN) -> dict | None:
    """The outline's edges (pixel centres) and half-width, searched in the
    left three quarters of the image above the time panel."""
    w, h = im.size
    px = im.load()
    xs, ys = range(0, 3 * w // 4), range(0, 4 * h // 5)
    mask = [[near(px[x, y], frame, FRAME_TOLERANCE) for x in xs] for y in ys]
    cols = [x for x in xs if longest_run([row[x] for row in mask]) >= min_run]
    rows = [y for y in ys if longest_run(mask[y]) >= min_run]
    cb, rb = bands(cols), bands(rows)
    if len(cb) < 2 or len(rb) < 2:
        return None
    # The outermost bands: the cell's edges.
    left, right, top, bottom = cb[0], cb[-1], rb[0], rb[-1]
    half = max(len(b) for b in (left, right, top, bottom)) / 2
    return {
        "x0": (left[0] + left[-1]) / 2,
        "x1": (right[0] + right[-1]) / 2,
        "y0": (top[0] + top[-1]) / 2,
        "y1": (bottom[0] + bottom[-1]) / 2,
        "half": half,
    }


def mismatch(px, pairs: list[tuple[tuple[int, int], tuple[int, int]]]) -> tuple[float, float]:
    """The fraction of pixel pairs of different classes, and the fraction of
    the first pixels that are not background."""
    bad = covered = 0
    for a, b in pairs:
        ca = classify(px[a])
        bad += ca != classify(px[b])
        covered += ca != "background"
    n = max(len(pairs), 1)
    return bad / n, covered / n


def periodicity(im: Image.Image, f: dict) -> dict[str, float]:
    """Mismatch fractions of the four edge comparisons (each at the best of
    the periods P - 1, P, P + 1), the coverage of the strips, and a control
    (see the module docs)."""
    px = im.load()
    x0, x1, y0, y1 = (round(f[k]) for k in ("x0", "x1", "y0", "y1"))
    h = int(f["half"] + 0.5) + 1 + INSET
    ds = range(h, h + STRIP)
    rows = range(y0 + h, y1 - h + 1)
    cols = range(x0 + h, x1 - h + 1)
    edges = {
        "left": (x1 - x0, lambda p: [((x0 + d, y), (x0 + d + p, y)) for d in ds for y in rows]),
        "right": (x1 - x0, lambda p: [((x1 - d, y), (x1 - d - p, y)) for d in ds for y in rows]),
        "top": (y1 - y0, lambda p: [((x, y0 + d), (x, y0 + d + p)) for d in ds for x in cols]),
        "bottom": (y1 - y0, lambda p: [((x, y1 - d), (x, y1 - d - p)) for d in ds for x in cols]),
    }
    out: dict[str, float] = {}
    covered = []
    for edge, (period, pairs) in edges.items():
        best = min(mismatch(px, pairs(period + k)) for k in (-1, 0, 1))
        out[edge] = best[0]
        covered.append(best[1])
    out["covered"] = min(covered)
    # Control: the left strip against the strip half a box away, which a
    # periodic picture has no reason to match.
    out["control"] = mismatch(px, edges["left"][1]((x1 - x0) // 2))[0]
    return out


def colour_pixels(im: Image.Image, box: tuple[int, int, int, int], ref: tuple[int, int, int]) -> int:
    region = im.crop(box)
    hist = region.getcolors(maxcolors=region.size[0] * region.size[1])
    return sum(n for n, c in hist if near(c, ref, LINE_TOLERANCE))


def measure(path: str, frame: tuple[int, int, int] = FRAME, min_run: int = MIN_RUN) -> dict:
    im = Image.open(path).convert("RGB")
    w, h = im.size
    left = im.crop((0, 0, w // 2, h))
    hist = left.getcolors(maxcolors=w * h)  # [(count, (r, g, b)), ...]

    def count(ref: tuple[int, int, int]) -> int:
        return sum(n for n, c in hist if near(c, ref, TOLERANCE))

    m: dict = {"width": w, "height": h, "colours": len(hist), "blue": count(BLUE), "orange": count(ORANGE)}
    m["frame"] = find_frame(im, frame, min_run)
    m["periodic"] = periodicity(im, m["frame"]) if m["frame"] else None
    # The plots: right of the packing's view, above the time panel.
    x_plots = int(0.6 * w)
    if m["frame"]:
        x_plots = max(x_plots, int(m["frame"]["x1"] + (m["frame"]["x1"] - m["frame"]["x0"]) / 2))
    plots = (min(x_plots, w - 1), 0, w, 4 * h // 5)
    m["series"] = {name: colour_pixels(im, plots, ref) for name, ref in SERIES.items()}
    m["markers"] = {name: colour_pixels(im, plots, ref) for name, ref in MARKERS.items()}
    return m


def verdict(m: dict) -> list[str]:
    """What fails (empty: all holds)."""
    bad = []
    if not (m["colours"] > MIN_COLOURS and m["blue"] >= MIN_PIXELS and m["orange"] >= MIN_PIXELS):
        bad.append("not the packing")
    if m["frame"] is None:
        bad.append("no frame")
    else:
        p = m["periodic"]
        for edge in ("left", "right", "top", "bottom"):
            if p[edge] > MAX_MISMATCH:
                bad.append(f"{edge} strip not periodic")
        if p["covered"] < MIN_COVERED:
            bad.append("strips mostly blank")
    for name, n in m["series"].items():
        if n < MIN_LINE_PIXELS:
            bad.append(f"{name} panel empty")
    if sum(m["markers"].values()) < MIN_MARKER_PIXELS:
        bad.append("no contact change marked")
    return bad


def report(path: str, m: dict, bad: list[str]) -> str:
    f, p = m["frame"], m["periodic"]
    frame = (
        f"frame x {f['x0']:.1f}..{f['x1']:.1f}, y {f['y0']:.1f}..{f['y1']:.1f} (half-width {f['half']:.1f} px)"
        if f
        else "no frame"
    )
    per = (
        "strip mismatch left {left:.3f} right {right:.3f} top {top:.3f} bottom {bottom:.3f} (<= {lim}), "
        "control {control:.3f}, covered {covered:.2f} (>= {cov})".format(**p, lim=MAX_MISMATCH, cov=MIN_COVERED)
        if p
        else "no periodicity measured"
    )
    series = ", ".join(f"{k} {v}" for k, v in m["series"].items())
    markers = ", ".join(f"{k} {v}" for k, v in m["markers"].items())
    return (
        f"{path}: {m['width']}x{m['height']}, left half: {m['colours']} colours (> {MIN_COLOURS}), "
        f"{m['blue']} blue px, {m['orange']} orange px (>= {MIN_PIXELS} each); {frame}; {per}; "
        f"series px: {series} (>= {MIN_LINE_PIXELS}); markers px: {markers}: "
        + ("ok" if not bad else "NOT ok: " + ", ".join(bad))
    )


def main() -> int:
    path = sys.argv[1]
    m = measure(path)
    bad = verdict(m)
    if "--quiet" not in sys.argv:
        print(report(path, m, bad))
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
