"""The co-simulation: KS1 ego, libsumo targets, the paper's observation, reward and curricula.

Importing this package registers the Gymnasium ids ``junction/FourWay-v0`` and
``junction/TJunction-v0``; nothing is started at import.
"""

from env.adapters.registration import register_envs

register_envs()
