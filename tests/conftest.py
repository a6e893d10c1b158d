import os
from pathlib import Path

import pytest

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models" / "ez-tree"


@pytest.fixture(scope="session")
def gl_ctx():
    """One headless EGL context for the whole run (llvmpipe without a GPU)."""
    from shared.gl import create_context

    ctx = create_context(window=False)
    yield ctx
    ctx.release()


@pytest.fixture(scope="session")
def ez_tree_dir():
    if not MODELS.is_dir():
        pytest.skip(f"test models not found at {MODELS}")
    return MODELS
