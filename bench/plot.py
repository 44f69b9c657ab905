"""Log-log plots drawn with numpy (no matplotlib): axes, decade ticks, labels in a 5×7 bitmap
font, polylines and markers; written as PNG with OpenImageIO. No bpy.

    panels = [Panel(title, [Series(label, xs, ys, colour, marker, line)], xlabel, ylabel)]
    write_png(path, panels, columns=3)
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

# 5×7 glyphs, rows top to bottom; '#' = ink. Text is drawn upper-case.
_GLYPHS = {
    " ": ["     "] * 7,
    "0": [" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "],
    "1": ["  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "],
    "2": [" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"],
    "3": ["#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "],
    "4": ["   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "],
    "5": ["#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "],
    "6": ["  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "],
    "7": ["#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "],
    "8": [" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "],
    "9": [" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "],
    "A": [" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"],
    "B": ["#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "],
    "C": [" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "],
    "D": ["#### ", "#   #", "#   #", "#   #", "#   #", "#   #", "#### "],
    "E": ["#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"],
    "F": ["#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "],
    "G": [" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"],
    "H": ["#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"],
    "I": [" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "],
    "J": ["  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "],
    "K": ["#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"],
    "L": ["#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"],
    "M": ["#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"],
    "N": ["#   #", "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #"],
    "O": [" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "],
    "P": ["#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "],
    "Q": [" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"],
    "R": ["#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"],
    "S": [" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "],
    "T": ["#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "],
    "U": ["#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "],
    "V": ["#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "],
    "W": ["#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "],
    "X": ["#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"],
    "Y": ["#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "],
    "Z": ["#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"],
    ".": ["     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "],
    ",": ["     ", "     ", "     ", "     ", " ##  ", "  #  ", " #   "],
    "-": ["     ", "     ", "     ", "#####", "     ", "     ", "     "],
    "+": ["     ", "  #  ", "  #  ", "#####", "  #  ", "  #  ", "     "],
    "/": ["    #", "    #", "   # ", "  #  ", " #   ", "#    ", "#    "],
    "(": ["   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "],
    ")": [" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "],
    "=": ["     ", "     ", "#####", "     ", "#####", "     ", "     "],
    ":": ["     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "],
    "%": ["##   ", "##  #", "   # ", "  #  ", " #   ", "#  ##", "   ##"],
    "×": ["     ", "#   #", " # # ", "  #  ", " # # ", "#   #", "     "],
    "²": [" ##  ", "#  # ", "  #  ", " #   ", "#### ", "     ", "     "],
    "^": ["  #  ", " # # ", "#   #", "     ", "     ", "     ", "     "],
    "_": ["     ", "     ", "     ", "     ", "     ", "     ", "#####"],
    ">": [" #   ", "  #  ", "   # ", "    #", "   # ", "  #  ", " #   "],
    "<": ["   # ", "  #  ", " #   ", "#    ", " #   ", "  #  ", "   # "],
    "'": ["  #  ", "  #  ", " #   ", "     ", "     ", "     ", "     "],
}
_FONT = {ch: np.array([[c == "#" for c in row] for row in rows], dtype=bool) for ch, rows in _GLYPHS.items()}

PALETTE = {
    "black": (0.0, 0.0, 0.0), "grey": (0.55, 0.55, 0.55), "light": (0.88, 0.88, 0.88),
    "blue": (0.12, 0.35, 0.85), "orange": (0.95, 0.5, 0.05), "green": (0.1, 0.6, 0.2),
    "red": (0.85, 0.1, 0.1), "purple": (0.55, 0.2, 0.7), "brown": (0.55, 0.35, 0.15),
    "cyan": (0.0, 0.6, 0.7), "pink": (0.9, 0.3, 0.6), "darkred": (0.5, 0.05, 0.05),
    "olive": (0.5, 0.5, 0.1),
}


@dataclasses.dataclass
class Series:
    label: str
    xs: list
    ys: list
    colour: str = "blue"
    marker: str = "o"       # o (square dot), x, + or ''
    line: bool = True


@dataclasses.dataclass
class Panel:
    title: str
    series: list
    xlabel: str = "SECONDS"
    ylabel: str = "RMSE"


class Canvas:
    def __init__(self, width: int, height: int):
        self.img = np.ones((height, width, 3), dtype=np.float32)

    def _put(self, ys, xs, colour):
        h, w, _ = self.img.shape
        ys, xs = np.asarray(ys), np.asarray(xs)
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        self.img[ys[ok], xs[ok]] = PALETTE.get(colour, colour)

    def rect(self, x0, y0, x1, y1, colour):
        x0, x1 = sorted((int(x0), int(x1)))
        y0, y1 = sorted((int(y0), int(y1)))
        h, w, _ = self.img.shape
        self.img[max(0, y0):min(h, y1 + 1), max(0, x0):min(w, x1 + 1)] = PALETTE.get(colour, colour)

    def line(self, x0, y0, x1, y1, colour, width=1):
        n = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        t = np.linspace(0.0, 1.0, n)
        xs = np.round(x0 + (x1 - x0) * t).astype(int)
        ys = np.round(y0 + (y1 - y0) * t).astype(int)
        r = width // 2
        for dy in range(-r, width - r):
            for dx in range(-r, width - r):
                self._put(ys + dy, xs + dx, colour)

    def marker(self, x, y, kind, colour, size=4):
        x, y = int(round(x)), int(round(y))
        if kind == "o":
            self.rect(x - size + 1, y - size + 1, x + size - 1, y + size - 1, colour)
        elif kind == "x":
            self.line(x - size, y - size, x + size, y + size, colour, 2)
            self.line(x - size, y + size, x + size, y - size, colour, 2)
        elif kind == "+":
            self.line(x - size, y, x + size, y, colour, 2)
            self.line(x, y - size, x, y + size, colour, 2)

    def text(self, x, y, s, colour="black", scale=1, vertical=False):
        """Top-left at (x, y); vertical text runs bottom to top."""
        cx = 0
        for ch in str(s).upper():
            glyph = _FONT.get(ch, _FONT[" "])
            gy, gx = np.nonzero(np.kron(glyph, np.ones((scale, scale), dtype=bool)))
            if vertical:
                self._put(y - cx - gx, x + gy, colour)
            else:
                self._put(y + gy, x + cx + gx, colour)
            cx += 6 * scale
        return cx


def text_width(s, scale=1):
    return 6 * scale * len(str(s))


def _decades(lo, hi):
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    if b - a < 1:
        b = a + 1
    return a, b


def _fmt_decade(e):
    v = 10.0 ** e
    if -3 <= e <= 4:
        return f"{v:g}"
    return f"1E{e}"


def draw_panel(c: Canvas, x0, y0, w, h, panel: Panel):
    left, right, top, bottom = 62, 10, 24, 46
    px0, py0, px1, py1 = x0 + left, y0 + top, x0 + w - right, y0 + h - bottom
    xs = [v for s in panel.series for v in s.xs if v and v > 0 and math.isfinite(v)]
    ys = [v for s in panel.series for v in s.ys if v and v > 0 and math.isfinite(v)]
    c.text(x0 + left, y0 + 6, panel.title, "black", 1)
    if not xs or not ys:
        c.text(px0 + 10, (py0 + py1) // 2, "NO DATA", "grey")
        return
    xa, xb = _decades(min(xs), max(xs))
    ya, yb = _decades(min(ys), max(ys))

    def X(v):
        return px0 + (math.log10(v) - xa) / (xb - xa) * (px1 - px0)

    def Y(v):
        return py1 - (math.log10(v) - ya) / (yb - ya) * (py1 - py0)
    for e in range(xa, xb + 1):
        for m in range(1, 10):
            v = m * 10.0 ** e
            if 10.0 ** xa <= v <= 10.0 ** xb:
                c.line(X(v), py0, X(v), py1, "light" if m > 1 else "grey")
        lab = _fmt_decade(e)
        c.text(int(X(10.0 ** e)) - text_width(lab) // 2, py1 + 6, lab)
    for e in range(ya, yb + 1):
        for m in range(1, 10):
            v = m * 10.0 ** e
            if 10.0 ** ya <= v <= 10.0 ** yb:
                c.line(px0, Y(v), px1, Y(v), "light" if m > 1 else "grey")
        lab = _fmt_decade(e)
        c.text(px0 - 6 - text_width(lab), int(Y(10.0 ** e)) - 3, lab)
    c.rect(px0, py0, px1, py0, "black")
    c.rect(px0, py1, px1, py1, "black")
    c.rect(px0, py0, px0, py1, "black")
    c.rect(px1, py0, px1, py1, "black")
    c.text((px0 + px1) // 2 - text_width(panel.xlabel) // 2, py1 + 20, panel.xlabel)
    c.text(x0 + 4, (py0 + py1) // 2 + text_width(panel.ylabel) // 2, panel.ylabel, vertical=True)
    # series
    ly = py0 + 6
    for s in panel.series:
        pts = [(X(a), Y(b)) for a, b in zip(s.xs, s.ys)
               if a and b and a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)]
        if s.line:
            for (a1, b1), (a2, b2) in zip(pts, pts[1:]):
                c.line(a1, b1, a2, b2, s.colour, 2)
        for a, b in pts:
            if s.marker:
                c.marker(a, b, s.marker, s.colour)
        # legend, top right inside the plot
        lx = px1 - 8 - text_width(s.label) - 18
        c.rect(lx - 2, ly - 2, px1 - 4, ly + 9, (1.0, 1.0, 1.0))
        if s.marker:
            c.marker(lx + 6, ly + 3, s.marker, s.colour, 3)
        if s.line:
            c.line(lx, ly + 3, lx + 12, ly + 3, s.colour, 2)
        c.text(lx + 18, ly, s.label, s.colour)
        ly += 12


def render(panels, columns=3, panel_size=(460, 340)) -> np.ndarray:
    rows = max(1, math.ceil(len(panels) / columns))
    w, h = panel_size
    c = Canvas(columns * w, rows * h)
    for i, p in enumerate(panels):
        draw_panel(c, (i % columns) * w, (i // columns) * h, w, h, p)
    return c.img


def write_png(path, panels, columns=3, panel_size=(460, 340)):
    import OpenImageIO as oiio
    img = render(panels, columns, panel_size)
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], 3, "uint8")
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise RuntimeError(f"cannot write {path}: {oiio.geterror()}")
    out.write_image(img)
    out.close()
    return path
