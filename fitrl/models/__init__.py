"""Actor and critic networks (shared LSTM/MLP stack encoders) and actors saved on disk (weights + the meta
that describes them; the env that meta describes is built by :mod:`fitrl.episodes`)."""

from fitrl.models.networks import NETWORK_PRESETS, make_actor, make_qvalue, network_kwargs

__all__ = ["NETWORK_PRESETS", "make_actor", "make_qvalue", "network_kwargs"]
