"""The normal equations' per-segment sums, compiled (numba; imported only where it is installed).

normal_equations (lm.py) needs, per segment, the sums of products of the parameter and
correction Jacobian columns over that segment's rows. numpy does them as 30-odd bincounts,
each a pass over every row; one compiled pass does them all, in the same row order (so the
same sums to the last bit). Cached on disk (rov_hil.core.jit).
"""

from __future__ import annotations

from rov_hil.core.jit import kernel


@kernel
def segment_sums(seg, jt, je, r, B, D, g_eta):
    """B[s] += jt_i^T je_i, D[s] += je_i^T je_i (upper triangle, mirrored after) and
    g_eta[s] += je_i r_i over samples i of segment s = seg[i]; the arrays start at zero.
    jt (k, n) and je (m, n) hold one Jacobian column per row, as replays.py makes them."""
    k, n = jt.shape
    m = je.shape[0]
    for i in range(n):
        s = seg[i]
        for a in range(k):
            ja = jt[a, i]
            for b in range(m):
                B[s, a, b] += ja * je[b, i]
        for a in range(m):
            ea = je[a, i]
            for b in range(a, m):
                D[s, a, b] += ea * je[b, i]
            g_eta[s, a] += ea * r[i]
    for s in range(D.shape[0]):
        for a in range(m):
            for b in range(a + 1, m):
                D[s, b, a] = D[s, a, b]
    return B, D, g_eta


__all__ = ["segment_sums"]
