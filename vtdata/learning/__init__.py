"""From a dataset to world-model inputs and back: the offline encoders (:mod:`~vtdata.learning.encoders`),
the latent cache (:mod:`~vtdata.learning.cache`) and world-model training (:mod:`~vtdata.learning.train`)."""
