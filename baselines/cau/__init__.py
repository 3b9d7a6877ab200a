"""CAU prediction: ChoreoNet (stage one of the paper), its ablations and the music-blind n-gram floor.

Modules, by layer:

``data``      the dances of a dataset and the music of their tracks; vocabulary, splits, folds.
``choreonet`` the models: ChoreoNet, NonRecurrent and OneToOne (config dataclasses, shape comments).
``ngram``     the n-gram floor per dance type (interpolated Kneser-Ney, nltk).
``generate``  Algorithm 1: a CAU sequence for a piece of music, bounded by span, steps or the model.
``train``     training, early stopping on the validation tracks, saved runs (safetensors + JSON).
``metrics``   BLEU-1..4 (sacrebleu, settings in its docstring) and the per-dance metrics.
``score``     a run or foreign predictions scored against a dataset: the paper's table.
``protocol``  the k-fold protocol over tracks; ``remote`` runs its folds on a Dask cluster.
``report``    the protocol's tables as Markdown.
``retrain``   retraining on new annotations, with the regression gate.
``predict``   one music file to a dance (and a draft in a dataset); ``batch`` many files.
"""
