"""mate_train: a small state-based behaviour-cloning policy for datasets exported by `mate export`,
and the collect → export → train → evaluate loop around it (`loop.py`).

The policy is a numpy MLP (no PyTorch): the input is the focal robot's 46-D state, the
partner-conditioned scene (`partner.object_positions`, `partner.articulation_positions`,
`partner.base_pose`) and the episode time; the output is a chunk of 78-D actions. Features and
targets are normalized by the training set's mean and spread; training is Adam on the mean
squared error, minibatches drawn by the dataset's EAIS plan or by its uniform plan
(`mate_sampler`), the paper's Table-3 ablation.

- `mate_train.data`: the exported parquet as arrays, the feature vector, action chunks;
- `mate_train.mlp`: the MLP, its Adam step, saving and loading (`.npz`);
- `mate_train.train`: `python -m mate_train.train DATASET --sampling eais --out model.npz`;
- `mate_train.policy`: `MlpPolicy`, a `mate_client.Policy` served by `mate-policy`
  (`mate eval --policy "cmd:mate-policy mate_train.policy:MlpPolicy model.npz {endpoint} ..."`).
"""
