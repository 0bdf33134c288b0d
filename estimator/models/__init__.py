"""Neural networks of the estimators (torch), one family per module, with a registry of named configs.

``sunnet``: the single-image sun-direction network of Sec. 4.2.1 / Fig. 4.6 (ResNeXt bottlenecks + CBAM).
``e2e``: the end-to-end spatio-temporal Transformer of Sec. 4.2.2 / Fig. 4.2.
"""

from .e2e import E2E_CONFIGS, E2EConfig, E2ENet, build_e2e  # noqa: F401,E402
from .sunnet import SUNNET_CONFIGS, SunNet, SunNetConfig, build_sunnet  # noqa: F401
