"""Procedural bark and leaf textures for the plant models (pure numpy, no files).

Every texture is an RGBA ``uint8`` array of shape ``(size, size, 4)``; ``size``
is a power of two, at least 8 (default 256). The same ``seed`` always gives the
same bytes; a different seed gives a different texture of the same kind.

Texture space
-------------
Array element ``[row, col]`` is the texel at ``u = (col + 0.5) / size`` and
``v = (row + 0.5) / size``: rows are stored in the order ``glTexImage2D`` reads
them, so row 0 is ``v = 0``. (Viewed as a PNG, row 0 is the *top* of the image,
so leaves appear upside down there; ``save_png`` writes the array as it is.)

* Bark: ``u`` (columns) runs around the branch circumference, ``v`` (rows)
  along the branch. Bark tiles in ``u`` (it wraps around a cylinder) and in
  ``v`` (so it can repeat along a long branch). Alpha is 255 everywhere.
* Leaves: alpha is the leaf shape (255 inside, exactly 0 outside, a one-texel
  anti-aliased edge). The leaf base / petiole is at ``LEAF_ATTACH_UV`` =
  ``(0.5, 0.0)``, the bottom edge centre (row 0, column size/2), and the tip
  points towards ``v = 1``: a quad with uv (0,0)-(1,1) hung from the midpoint
  of its bottom edge grows out of the twig. RGB outside the shape is the
  leaf's mean colour, so mipmapping does not bleed dark fringes.

Noise is hash-based value noise on an integer lattice with a whole number of
cells per texture, which is what makes it periodic: the lattice is indexed
modulo its period, so texel column ``size - 1`` continues into column 0.

Speed: everything is whole-array numpy at float32. Two things are avoided on
purpose: ``np.where`` and transcendental functions on full (size, size) arrays
(several times slower than arithmetic; masks are multiplied in instead and
profiles are evaluated per row), and BLAS matrix products (OpenBLAS threading
can make a small product take milliseconds on a 2-core machine).

Modules: :mod:`.texels` (float32 texel grid, colour planes, argument checks,
RGBA packing, PNG output), :mod:`.noise` (hashing, value, fractal and cellular
noise), :mod:`.bark`, :mod:`.leaf_parts` (the signed-distance pieces leaves are
built from) and :mod:`.leaves`.  Names with a leading underscore are private
to the package.
"""
from shared.plant.textures.bark import BARK_KINDS, bark_texture
from shared.plant.textures.leaves import LEAF_ATTACH_UV, SHAPES, leaf_texture
from shared.plant.textures.noise import fractal_noise, value_noise
from shared.plant.textures.texels import save_png

__all__ = ["SHAPES", "BARK_KINDS", "LEAF_ATTACH_UV", "bark_texture", "leaf_texture", "value_noise", "fractal_noise",
           "save_png"]
