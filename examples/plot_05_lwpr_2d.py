"""
LWPR on a 2-D function, Jacobian checked
========================================

Learn a smooth 2-D function online with :class:`ilqg_ld.LWPR`, then check its
predictions and its analytic Jacobian (``predict_jacobian``) against the true
function and the true derivatives. The planner uses exactly these Jacobians when it
linearises a learned model, so their accuracy matters as much as the values'.

Use ``cutoff=0`` for derivatives: a positive cutoff drops weakly active receptive
fields and makes the prediction discontinuous.
"""
import matplotlib.pyplot as plt
import numpy as np

import ilqg_ld


def f(X):
    return np.sin(2 * X[:, 0]) * np.cos(X[:, 1])


def grad_f(X):
    return np.stack([2 * np.cos(2 * X[:, 0]) * np.cos(X[:, 1]),
                     -np.sin(2 * X[:, 0]) * np.sin(X[:, 1])], axis=-1)


rng = np.random.default_rng(0)
X = rng.uniform(-1.5, 1.5, size=(3000, 2))
Y = (f(X) + 0.02 * rng.standard_normal(len(X)))[:, None]

# %%
# Learn
# -----
# ``fit`` runs epochs over the data (each epoch a seeded permutation); ``update`` and
# ``partial_fit`` learn one sample or a stream of rows online.
model = ilqg_ld.LWPR(2, 1, init_D=4.0, init_alpha=100.0, w_gen=0.2, diag_only=False, meta=True)
model.fit(X, Y, n_epochs=5, seed=0)
print("receptive fields:", model.num_rfs)

# %%
# Check values and Jacobians on held-out points
# ---------------------------------------------
Xq = rng.uniform(-1.2, 1.2, size=(500, 2))
Y_hat, J = model.predict_jacobian(Xq)                 # J: (n, n_out, n_in)
value_rmse = np.sqrt(np.mean((Y_hat[:, 0] - f(Xq)) ** 2))
jac_err = np.linalg.norm(J[:, 0, :] - grad_f(Xq), axis=1) / np.linalg.norm(grad_f(Xq), axis=1)
print(f"value RMSE {value_rmse:.4f} (function range about ±1)")
print(f"Jacobian relative error: median {np.median(jac_err):.3f}, "
      f"90th percentile {np.percentile(jac_err, 90):.3f}")

# The Jacobian is the exact derivative of the prediction: compare with central
# differences of predict (cutoff 0).
h = 1e-6
fd = np.stack([(model.predict(Xq + h * e, cutoff=0.0) - model.predict(Xq - h * e, cutoff=0.0))
               [:, 0] / (2 * h) for e in np.eye(2)], axis=-1)
print(f"predict_jacobian vs finite differences of predict: max abs difference "
      f"{np.abs(J[:, 0, :] - fd).max():.2e}")

# %%
# Plot the learned function and the error of its x-derivative
# ------------------------------------------------------------
g = np.linspace(-1.2, 1.2, 61)
G = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
Yg, Jg = model.predict_jacobian(G)
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
im0 = axes[0].pcolormesh(g, g, Yg[:, 0].reshape(61, 61), shading="auto")
axes[0].set(title="LWPR prediction", xlabel="x1", ylabel="x2", aspect="equal")
fig.colorbar(im0, ax=axes[0])
im1 = axes[1].pcolormesh(g, g, (Jg[:, 0, 0] - grad_f(G)[:, 0]).reshape(61, 61),
                         shading="auto", cmap="RdBu_r")
axes[1].set(title="error of d y / d x1", xlabel="x1", aspect="equal")
fig.colorbar(im1, ax=axes[1])
fig.tight_layout()
