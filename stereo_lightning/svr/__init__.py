"""The SVR baseline of thesis chapter II: HOG features → optional PCA → SVR or linear regression.

`python -m stereo_lightning.svr fit --data datasets/sphere --out runs/svr/<name>` searches the
docs/thesis.md §5 grid with a halving grid search, applies the over-fit rule on the manifest's
``holdout`` split, retrains the winner on all non-test data and reports its ``test`` error;
`python -m stereo_lightning.svr predict` reloads the saved pipeline. Images come from
`stereo_lightning.data.cache.load_split_arrays`, the same loader the CNNs use. No torch here
except for the TensorBoard writer, which is imported late.
"""
