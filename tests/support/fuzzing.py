"""Random edits of a valid text file, for the readers' fuzzers (BVH, ASF/AMC)."""

from __future__ import annotations

import random
import re
from collections.abc import Sequence

from hypothesis import strategies as st

NUMBER = re.compile(rb"-?\d[\d.eE+-]*")
LINE_ENDINGS = [b"\r\n", b"\r", b"\n\n", b" \n"]


@st.composite
def mutations(
    draw: st.DrawFn,
    data: bytes,
    *,
    tokens: Sequence[bytes],
    odd_numbers: Sequence[bytes],
    edits: Sequence[str],
    counts: re.Pattern[bytes] | None = None,
) -> bytes:
    """Apply 1-4 random edits to ``data``, anywhere in it.

    ``edits`` names the kinds used: ``flip``, ``insert`` (one of ``tokens``, random bytes, an
    integer or a float), ``delete``, ``truncate``, ``dup-line``, ``drop-line``, ``swap-lines``,
    ``endings``, ``number`` (a number replaced by one of ``odd_numbers`` or a float) and
    ``count`` (the same for the spans ``counts`` matches, such as a declared size).
    """
    # Positions come from a Random seeded by hypothesis: its own integers (and st.randoms) favour
    # small values, which would put most edits on the first line.
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(list(edits)))
        at = rnd.randint(0, len(data))
        if kind == "flip" and data:
            at = min(at, len(data) - 1)
            data = data[:at] + bytes([draw(st.integers(1, 255))]) + data[at + 1 :]
        elif kind == "insert":
            token = draw(
                st.sampled_from(list(tokens))
                | st.binary(min_size=1, max_size=8).map(lambda b: b.replace(b"\x00", b"\x01"))
                | st.integers().map(lambda i: str(i).encode())
                | st.floats().map(lambda f: repr(f).encode())
            )
            data = data[:at] + token + data[at:]
        elif kind == "delete":
            data = data[:at] + data[at + draw(st.integers(1, 40)) :]
        elif kind == "truncate":
            data = data[:at]
        elif kind in ("dup-line", "drop-line", "swap-lines"):
            lines = data.split(b"\n")
            i, j = rnd.randrange(len(lines)), rnd.randrange(len(lines))
            if kind == "swap-lines":
                lines[i], lines[j] = lines[j], lines[i]
            else:
                repeat = draw(st.integers(2, 50)) if kind == "dup-line" else 0
                lines = [*lines[:i], *[lines[i]] * repeat, *lines[i + 1 :]]
            data = b"\n".join(lines)
        elif kind in ("number", "count"):
            pattern = NUMBER if kind == "number" else counts
            spans = [] if pattern is None else [m.span() for m in pattern.finditer(data)]
            if spans:
                start, end = rnd.choice(spans)
                new = draw(
                    st.sampled_from(list(odd_numbers)) | st.floats().map(lambda f: repr(f).encode())
                )
                data = data[:start] + (b" " if kind == "count" else b"") + new + data[end:]
        elif kind == "endings":
            data = data.replace(b"\n", draw(st.sampled_from(LINE_ENDINGS)))
    return data
