"""pyplot on the Agg backend (files only, no window), for every module that draws a figure: the one place
where the backend is chosen before pyplot is imported."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt"]
