"""Values of the blocked saddle-point matrix by native (dolfinx CSR) block assembly.

The solver's matrix is one PETSc AIJ matrix: the blocked bilinear form (velocity, tension,
curvature) bordered by six rigid-mode rows and columns, filled from a preallocated COO value
buffer. Assembling the blocked form into a PETSc matrix first and copying its CSR values into
that buffer pays PETSc's insertion (``MatSetValuesLocal`` hashes every element entry) and one
more copy of the values. :class:`BlockAssembler` instead assembles each block into dolfinx's own
CSR matrix (``dolfinx.la.MatrixCSR``, expanded block mode) and copies the values of its owned
rows into a contiguous slice of the COO buffer. The COO pattern is made from the blocks' own CSR
patterns in the same order (:attr:`BlockAssembler.rows`, :attr:`BlockAssembler.cols`, global
indices of the monolithic matrix), so no permutation is needed.

A block is re-assembled only when the geometry or the value of one of its constants changed
since its last assembly: the two half steps of the extrapolated scheme that share X^n then
re-assemble only the block with 1/dt in it. Blocks whose forms have coefficients (fields that
can change without the geometry changing) are always re-assembled.

dolfinx's Python CSR assembly refuses blocks with different row and column block sizes (the
tension blocks: vector P2 against scalar P1). They are assembled with the scalar space embedded
as component 0 of a vector P1 space of the same dofmap (the caller builds those forms); only
that component's rows or columns are kept.

Measured on the paper's 3230-vertex mesh: the same values to the last bit as the PETSc path, in
about 0.6 of its time (docs/performance.md).
"""

from __future__ import annotations  # noqa: I001 (membrane_fem._backend first)

import dataclasses
from collections.abc import Sequence

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401  (PETSc before dolfinx)

import ufl
from dolfinx import fem, la


@dataclasses.dataclass
class _Block:
    """One block: its native matrix, which of its values go where in the buffer, its cache key."""

    index: tuple[int, int]
    form: fem.Form
    mat: la.MatrixCSR
    nnz: int  # values in the owned rows
    keep: np.ndarray | None  # the values kept (embedded component 0), None: all owned
    where: slice  # its slice of the value buffer
    constants: list  # the form's constants (their values are part of the key)
    static: bool  # no coefficients: the geometry and the constants determine the values
    key: tuple | None = None  # constant values of the buffer's values (with self._geometry)


class BlockAssembler:
    """Assembles the blocks of a blocked bilinear form into slices of one value buffer.

    Args:
        blocks: ``{(i, j): UFL form}`` for every non-empty block (compiled here).
        spaces: The true function space of every block row/column index (e.g. V, Q, K).
        embedded: For each index, whether the block forms use the scalar space as component 0
            of a 3-vector space with the same dofmap instead of the true space (see module).
        numbering: For each index, the global row/column of the monolithic matrix of every
            local unrolled dof of the true space (at least the owned ones, which must be
            contiguous).
        mesh: The mesh; the values of its geometry array are the geometry version.
    """

    def __init__(self, blocks: dict[tuple[int, int], ufl.Form], spaces: Sequence,
                 embedded: Sequence[bool], numbering: Sequence[np.ndarray],
                 mesh) -> None:
        self.mesh = mesh
        #: The blocks in buffer order.
        self.blocks: list[_Block] = []
        rows, cols = [], []
        offset = 0
        comm = mesh.comm
        # where each rank's owned dofs start, in each space's own numbering (unrolled) and in
        # the monolithic matrix: columns can be any rank's dofs, ghosts or not
        starts, firsts = [], []
        for W, g in zip(spaces, numbering, strict=True):
            imap, bs = W.dofmap.index_map, W.dofmap.index_map_bs
            nown = imap.size_local * bs
            first = int(g[0]) if nown else 0
            assert np.array_equal(g[:nown], first + np.arange(nown)), "owned rows not contiguous"
            starts.append(np.array(comm.allgather(imap.local_range[0] * bs), dtype=np.int64))
            firsts.append(np.array(comm.allgather(first), dtype=np.int64))
        for (i, j), ufl_form in blocks.items():
            form = fem.form(ufl_form)
            mat = fem.create_matrix(form, block_mode=la.BlockMode.expanded)
            # owned rows of the native matrix (3 per dof of an embedded scalar space)
            nown = (spaces[i].dofmap.index_map.size_local
                    * (3 if embedded[i] else spaces[i].dofmap.index_map_bs))
            ip = mat.indptr
            nnz = int(ip[nown])
            r = np.repeat(np.arange(nown, dtype=np.int64), np.diff(ip[: nown + 1]))
            # global (unrolled) columns in the column space's numbering
            c = mat.index_map(1).local_to_global(mat.indices[:nnz].astype(np.int32))
            c = c.astype(np.int64)
            keep = None
            if embedded[i] or embedded[j]:
                sel = np.ones(nnz, dtype=bool)
                if embedded[i]:
                    sel &= r % 3 == 0
                    r = r // 3
                if embedded[j]:
                    sel &= c % 3 == 0
                    c = c // 3
                keep = np.flatnonzero(sel)
                r, c = r[keep], c[keep]
            owner = np.searchsorted(starts[j], c, side="right") - 1
            rows.append(numbering[i][r])
            cols.append(firsts[j][owner] + c - starts[j][owner])
            n = len(r)
            consts = [k for k in ufl_form.constants() if isinstance(k, fem.Constant)]
            static = not ufl_form.coefficients()
            self.blocks.append(_Block(index=(i, j), form=form, mat=mat, nnz=nnz, keep=keep,
                                      where=slice(offset, offset + n), constants=consts,
                                      static=static))
            offset += n
        #: Global rows and columns of the block entries, in buffer order.
        self.rows = np.concatenate(rows)
        self.cols = np.concatenate(cols)
        self.size = offset
        self._geometry = None  # the geometry of the cached blocks
        #: Blocks assembled and blocks skipped (cache hits) so far.
        self.counts = {"assembled": 0, "skipped": 0}

    def assemble(self, out: np.ndarray, *, parallel: bool) -> None:
        """Write every block's values into its slice of ``out`` (re-assembling what changed).

        Collective: which blocks are re-assembled is decided jointly (one allreduce), so all
        ranks take part in the same ghost scatters even if a rank's own geometry or constants
        did not change.

        Args:
            out: The value buffer (at least :attr:`size` long); slices of blocks that did not
                change keep their values, so the same buffer must be passed every time.
            parallel: Accumulate ghost rows into their owners (more than one rank).
        """
        x = self.mesh.geometry.x
        moved = self._geometry is None or not np.array_equal(self._geometry, x)
        keys = [tuple(np.asarray(k.value).tobytes() for k in blk.constants)
                for blk in self.blocks]
        local = np.array([moved] + [not (blk.static and blk.key == key)
                                    for blk, key in zip(self.blocks, keys, strict=True)],
                         dtype=np.int32)
        flags = np.empty_like(local)
        self.mesh.comm.Allreduce(local, flags, op=MPI.MAX)
        if flags[0]:
            self._geometry = x.copy()
        for blk, key, redo in zip(self.blocks, keys, flags[1:], strict=True):
            if not (redo or flags[0]):
                self.counts["skipped"] += 1
                continue
            mat = blk.mat
            mat.data[:] = 0.0
            fem.assemble_matrix(mat, blk.form)
            if parallel:
                mat.scatter_reverse()
            out[blk.where] = mat.data[: blk.nnz] if blk.keep is None else mat.data[blk.keep]
            blk.key = key
            self.counts["assembled"] += 1

    def invalidate(self) -> None:
        """Forget the cached blocks (the next :meth:`assemble` re-assembles all). Call it on
        every rank."""
        for blk in self.blocks:
            blk.key = None
