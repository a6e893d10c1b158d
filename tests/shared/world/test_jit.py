"""The world's compiled kernels: a compile is announced, never a silent stall."""
import numba

import shared.world.jit  # noqa: F401  (installs the compile note)


def test_a_compile_of_a_world_kernel_is_announced_and_timed(capsys):
    def probe(v):
        return v * 2 + 1

    probe.__module__ = "shared.world.probe"  # as if one of the world's modules; not cached on disk
    fn = numba.njit(probe)
    assert fn(20) == 41
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("cloudforest: compiling shared.world.probe.")
    assert err[1].startswith("cloudforest: compiled in ") and err[1].endswith(" s")
    assert fn(1) == 3  # compiled already: nothing more to say
    assert capsys.readouterr().err == ""
