"""Where Frames come from: the catalogue clip (``clip.py``), any highway-env env (``env_camera.py``), and the
causal regime labels both use (``regimes.py``)."""
