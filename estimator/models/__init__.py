"""Neural networks of the estimators (torch), one family per module, with a registry of named configs.

``sunnet``: the single-image sun-direction network of Sec. 4.2.1 / Fig. 4.6 (ResNeXt bottlenecks + CBAM).
"""

from .sunnet import SUNNET_CONFIGS, SunNet, SunNetConfig, build_sunnet  # noqa: F401
