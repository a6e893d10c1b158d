"""Draw passes shared by the baker, the evaluator and the viewer.

Each pass owns its GL programs, buffers and textures and releases them; the
scene objects it draws (models, clouds, cameras, lights) hold no GL handles.
"""
