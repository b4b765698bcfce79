"""The two hosts of the browser UI over one shared :meth:`~app.hosts.base.Host.render_frame`:
:mod:`app.hosts.glfw_host` (the real window) and :mod:`app.hosts.headless` (EGL, offscreen: tests,
screenshots, benchmarks); :mod:`app.hosts.script` runs ``--script`` action lists in either."""
