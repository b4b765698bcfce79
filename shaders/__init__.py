"""GLSL shaders of the renderer, installed as the data package ``mocapsphere_shaders``
(see setup.py) and read with importlib.resources (``app/render/shaders.py``)."""
