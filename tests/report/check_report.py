"""Checks of report.html as headless Chromium rendered it (stdlib only).

usage: check_report.py RESULTS_DIR SCREENSHOT.png DOM.html SORTED_DOM.html WIDTH HEIGHT

- the screenshot is a PNG of the window's size and is not blank (enough
  non-white pixels, enough luminance variation);
- the DOM Chromium built has the cases table with one row per case of
  cases listed in summary.json (case_id 0..n-1, each once), each linking to
  its figures, and the inlined figures decoded (naturalWidth is not
  available in a DOM dump, so the data URIs are checked to be PNGs);
- the DOM of report.html?sort=rms_ms2 has the rows in increasing rms_ms2
  (the table's sorting script ran in the browser).
Exits non-zero with a message on any failure.
"""

import base64
import json
import re
import struct
import sys
import zlib


def fail(msg):
    print(f"report-check: FAILED: {msg}", file=sys.stderr)
    sys.exit(1)


def read_png(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        fail(f"{path} is not a PNG")
    pos, idat, ihdr = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    w, h, depth, color, _, _, interlace = ihdr
    if depth != 8 or interlace != 0 or color not in (2, 6):
        fail(f"unexpected PNG format depth={depth} color={color} interlace={interlace}")
    bpp = 3 if color == 2 else 4
    raw = zlib.decompress(idat)
    stride = w * bpp
    prev = bytearray(stride)
    rows = []
    i = 0
    for _ in range(h):
        f = raw[i]
        line = bytearray(raw[i + 1 : i + 1 + stride])
        i += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pr) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, bpp, rows


def main():
    results, shot, dom_path, sorted_path, width, height = sys.argv[1:7]
    width, height = int(width), int(height)
    summary = json.load(open(f"{results}/summary.json"))
    n = summary["cases"]["total"]

    w, h, bpp, rows = read_png(shot)
    if (w, h) != (width, height):
        fail(f"screenshot is {w}x{h}, expected {width}x{height}")
    lum = []
    for r in rows[::4]:
        for x in range(0, w * bpp, 4 * bpp):
            lum.append((r[x] + r[x + 1] + r[x + 2]) / 3)
    mean = sum(lum) / len(lum)
    sd = (sum((v - mean) ** 2 for v in lum) / len(lum)) ** 0.5
    ink = sum(1 for v in lum if v < 245) / len(lum)
    print(f"report-check: screenshot {w}x{h}, luminance sd {sd:.1f}, {100 * ink:.1f}% non-white")
    if sd < 8 or ink < 0.02:
        fail(f"the screenshot looks blank (luminance sd {sd:.1f}, {100 * ink:.2f}% non-white)")

    dom = open(dom_path, encoding="utf-8").read()
    if 'id="cases"' not in dom:
        fail("the rendered DOM has no cases table")
    table = dom.split('id="cases"', 1)[1].split("</table>", 1)[0]
    ids = [int(m) for m in re.findall(r'<tr data-case-id="(\d+)"', table)]
    if sorted(ids) != list(range(n)):
        fail(f"the table lists cases {ids}, expected 0..{n - 1} ({n} cases)")
    for i in range(n):
        if f'href="#case-{i}"' not in table or f'id="case-{i}"' not in dom:
            fail(f"case {i} has no link to its figures")
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', dom)
    if len(images) < 5 + n:
        fail(f"only {len(images)} inlined figures")
    for b64 in images:
        if base64.b64decode(b64[:16])[:8] != b"\x89PNG\r\n\x1a\n":
            fail("an inlined figure is not a PNG")
    for bad in ("http://", "https://"):
        if bad in dom:
            fail(f"the report refers to the network ({bad})")
    print(f"report-check: table lists all {n} cases; {len(images)} inlined figures")

    sorted_dom = open(sorted_path, encoding="utf-8").read()
    table = sorted_dom.split('id="cases"', 1)[1].split("</table>", 1)[0]
    head = table.split("</thead>", 1)[0]
    keys = re.findall(r'<th[^>]*data-key="([^"]+)"', head)
    if "rms_ms2" not in keys:
        fail(f"no rms_ms2 column in the table header: {keys}")
    col = keys.index("rms_ms2")
    if 'data-key="rms_ms2" data-order="asc"' not in head and 'data-order="asc" data-key="rms_ms2"' not in head \
            and not re.search(r'<th[^>]*data-key="rms_ms2"[^>]*data-order="asc"', head):
        fail("the rms_ms2 header is not marked sorted ascending: the sorting script did not run")
    body = table.split("<tbody>", 1)[1]
    values = []
    for row in re.findall(r"<tr data-case-id=\"\d+\"[^>]*>(.*?)</tr>", body, re.S):
        cells = re.findall(r"<td([^>]*)>", row)
        m = re.search(r'data-v="([^"]+)"', cells[col])
        values.append(float(m.group(1)) if m else float("nan"))
    if len(values) != n:
        fail(f"the sorted table has {len(values)} rows, expected {n}")
    if values != sorted(values):
        fail(f"report.html?sort=rms_ms2 rows are not in increasing rms_ms2: {values}")
    print(f"report-check: ?sort=rms_ms2 orders the {n} rows by rms_ms2")


main()
