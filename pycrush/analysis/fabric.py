r"""Contact fabric tensor (Thornton 2000): Phi_ij = (1/N_c) sum_c n_i^c n_j^c.

Over particle-particle contacts by default (walls are not part of the granular fabric);
principal values Phi_1 >= Phi_2 >= Phi_3 (trace 1), and the deviator Phi_1 - Phi_3.
"""
from __future__ import annotations

import numpy as np

from ..state import ContactTable


def fabric_tensor(normals) -> np.ndarray:
    n = np.asarray(normals, float)
    if len(n) == 0:
        return np.full((3, 3), np.nan)
    return np.einsum("ci,cj->ij", n, n) / len(n)


def fabric_of(contacts: ContactTable, include_walls: bool = False) -> dict:
    sel = np.ones(len(contacts), bool) if include_walls else contacts.id2 >= 0
    phi = fabric_tensor(contacts.normal[sel])
    if not np.all(np.isfinite(phi)):
        return dict(tensor=phi, principal=np.full(3, np.nan), deviator=np.nan, contacts=0)
    principal = np.sort(np.linalg.eigvalsh(phi))[::-1]
    return dict(tensor=phi, principal=principal, deviator=float(principal[0] - principal[2]),
                contacts=int(sel.sum()))
