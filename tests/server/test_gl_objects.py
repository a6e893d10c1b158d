"""GL objects owned by a bake are released even when the bake fails."""
import pytest

from server.bake.gl_objects import GLObjects


class Fake:
    def __init__(self, name, log):
        self.name, self.log = name, log

    def release(self):
        self.log.append(self.name)


def test_owned_objects_are_released_last_first_on_error():
    log = []
    with pytest.raises(RuntimeError), GLObjects() as gl:
        a = gl.own(Fake("vbo", log))
        gl.own(Fake("fbo", log))
        assert a.name == "vbo"
        raise RuntimeError("bake failed")
    assert log == ["fbo", "vbo"]
