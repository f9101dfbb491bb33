"""Exact references shared by the tests of the central route's evaluation gate
(tests/lti/test_norms.py) and of the loop-shifted controller (tests/synthesis/test_loop_shift.py):
a loop's DC gain from its float matrices in rational arithmetic, against which a floating-point
evaluation is judged."""
from fractions import Fraction

import numpy as np

__all__ = ["exact_dc"]


def exact_dc(A, B, C, D):
    """``C (−A)^{-1} B + D`` of the float matrices in exact rational arithmetic (Gauss–Jordan)."""
    n = A.shape[0]
    M = [[Fraction(float(-A[i, j])) for j in range(n)] + [Fraction(float(b)) for b in B[i]] for i in range(n)]
    for i in range(n):
        p = max(range(i, n), key=lambda r: abs(M[r][i]))
        M[i], M[p] = M[p], M[i]
        for r in range(n):
            if r != i and M[r][i] != 0:
                f = M[r][i] / M[i][i]
                M[r] = [a - f * c for a, c in zip(M[r], M[i])]
    X = [[M[i][n + k] / M[i][i] for k in range(B.shape[1])] for i in range(n)]
    return np.array([[float(sum(Fraction(float(C[q, i])) * X[i][k] for i in range(n)) + Fraction(float(D[q, k])))
                      for k in range(B.shape[1])] for q in range(C.shape[0])])
