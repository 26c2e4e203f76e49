import numpy as np
import pytest

from mirrorfit.rvm.kmeans import KMeans, nearest
from mirrorfit.rvm.regressor import RVMRegressor, _FastRVM
from mirrorfit.skeleton.pose_vector import NotFittedError


def blobs(seed: int, n_per=60):
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    return np.concatenate([c + rng.normal(0, 0.5, (n_per, 2)) for c in centres]), centres


def test_kmeans_is_deterministic_and_finds_separated_clusters():
    x, truth = blobs(0)
    a = KMeans(n_clusters=4, random_state=3).fit(x)
    b = KMeans(n_clusters=4, random_state=3).fit(x)
    np.testing.assert_array_equal(a.cluster_centers_, b.cluster_centers_)
    np.testing.assert_array_equal(a.labels_, b.labels_)
    found = a.cluster_centers_[nearest(truth, a.cluster_centers_)[0][:, 0]]
    np.testing.assert_allclose(found, truth, atol=0.3)
    assert len(np.unique(a.labels_)) == 4
    np.testing.assert_array_equal(a.predict(x), a.labels_)
    with pytest.raises(NotFittedError):
        KMeans(n_clusters=2).predict(x)


def test_kmeans_on_a_sample_and_more_centres_than_distinct_rows():
    x, _ = blobs(1, n_per=500)
    km = KMeans(n_clusters=4, max_samples=300, random_state=0).fit(x)
    assert km.labels_.shape == (2000,)  # every row assigned, not only the sample
    few = KMeans(n_clusters=5, random_state=0).fit(np.repeat([[1.0, 2.0], [3.0, 4.0]], 5, axis=0))
    assert np.isfinite(few.cluster_centers_).all() and few.inertia_ == pytest.approx(0.0)


CENTRES = np.array([[-2.0, 1.0], [2.5, 2.0], [0.5, -3.0]])


def sparse_problem(seed=0, n=300, noise=0.02):
    """Outputs that are combinations of three Gaussian bumps at training points."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-5, 5, (n, 2))
    x[:3] = CENTRES  # the bumps sit on training points
    d2 = ((x[:, None, :] - CENTRES[None]) ** 2).sum(-1)
    bumps = np.exp(-d2 / (2 * 1.5**2))
    mixing = np.array([[1.0, -2.0, 0.5, 3.0], [0.5, 1.0, -1.0, 0.0], [-1.5, 0.5, 2.0, 1.0]])
    clean = bumps @ mixing + [0.0, 1.0, -2.0, 5.0]
    return x, clean, clean + rng.normal(0, noise, clean.shape)


def test_rvm_recovers_a_sparse_function_with_shared_relevance_vectors():
    x, clean, noisy = sparse_problem()
    model = RVMRegressor(n_basis=300, width=1.5).fit(x, noisy)
    assert model.converged_
    assert 3 <= model.n_relevant_ <= 15  # of 300 candidates
    assert model.weights_.shape == (model.n_relevant_ + model.intercept_used_, 4)
    # The three true centres (or basis points next to them) are among the relevant ones.
    kept = model.relevance_vectors_
    assert np.sqrt(nearest(CENTRES, kept)[1][:, 0]).max() < 0.5
    x_new, clean_new, _ = sparse_problem(seed=1)
    pred, std = model.predict(x_new, return_std=True)
    rmse = np.sqrt(np.mean((pred - clean_new) ** 2, axis=0))
    assert np.all(rmse < 0.03), rmse
    assert std.shape == pred.shape and np.all(std > 0)
    # One output alone needs the same few basis functions: they are shared, not summed.
    alone = RVMRegressor(n_basis=300, width=1.5).fit(x, noisy[:, 0])
    assert alone.n_relevant_ <= model.n_relevant_ + 2
    assert alone.predict(x_new).shape == (300, 1)


def test_rank_one_updates_agree_with_a_fresh_posterior():
    x, _, noisy = sparse_problem(seed=2, noise=0.2)
    rvm = RVMRegressor(width=0.7)
    rvm.part_sizes_, rvm.block_widths_ = np.array([x.shape[1]]), np.array([0.7])
    phi = rvm._design(x, x, np.zeros(len(x), np.int64), True)
    ys = (noisy - noisy.mean(0)) / noisy.std(0)
    fast = _FastRVM(phi.T @ phi, phi.T @ ys, float(np.sum(ys * ys)), len(x), 1e-9, 10**9)
    fast.run(120)  # adds, re-estimates and deletes without any refresh
    kept = (fast.S.copy(), fast.Q.copy(), fast.mu.copy(), fast.sigma.copy())
    fast._recompute()
    for updated, fresh in zip(kept, (fast.S, fast.Q, fast.mu, fast.sigma), strict=True):
        np.testing.assert_allclose(updated, fresh, rtol=0, atol=1e-8 * np.abs(fresh).max())


def test_basis_from_kmeans_linear_kernel_and_round_trip():
    x, _, noisy = sparse_problem(seed=3)
    model = RVMRegressor(n_basis=40, kernel="linear", random_state=1).fit(x, noisy)
    assert len(model.basis_) <= 40 and set(model.basis_index_) <= set(range(len(x)))
    np.testing.assert_array_equal(model.basis_, x[model.basis_index_])
    again = RVMRegressor(n_basis=40, kernel="linear", random_state=1).fit(x, noisy)
    np.testing.assert_array_equal(again.relevance_, model.relevance_)
    restored = RVMRegressor.from_arrays(model.get_params(), model.to_arrays())
    np.testing.assert_array_equal(restored.predict(x), model.predict(x))


def test_unfitted_and_bad_inputs_are_refused():
    with pytest.raises(NotFittedError, match="fit"):
        RVMRegressor().predict(np.zeros((3, 2)))
    with pytest.raises(TypeError):
        RVMRegressor(100)  # keyword-only
    with pytest.raises(ValueError, match="kernel"):
        RVMRegressor(kernel="poly").fit(np.zeros((5, 2)), np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        RVMRegressor().fit(np.full((5, 2), np.nan), np.zeros(5))
    x, _, noisy = sparse_problem()
    model = RVMRegressor(n_basis=50, width=1.5).fit(x, noisy)
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        model.predict(np.zeros((3, 5)))


def test_output_scale_sets_the_units_of_the_shared_noise():
    x, clean, noisy = sparse_problem(seed=4)
    model = RVMRegressor(n_basis=300, width=1.5).fit(x, noisy, y_scale=[0.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(model.y_scale_, [noisy[:, 0].std(), 1.0, 1.0, 1.0])
    # One noise level in those units: every output's noise std is the same but the first's.
    np.testing.assert_allclose(model.noise_std_[1:], model.noise_std_[1])
    x_new, clean_new, _ = sparse_problem(seed=5)
    assert np.sqrt(np.mean((model.predict(x_new) - clean_new) ** 2)) < 0.03


def test_part_scale_lets_a_narrow_part_count_and_round_trips():
    # The target depends only on two columns that spread 100x less than two noise columns:
    # one kernel width over all columns cannot see them; a width per part can.
    rng = np.random.default_rng(6)
    signal = rng.uniform(-0.01, 0.01, (600, 2))
    x = np.concatenate([rng.uniform(-1, 1, (600, 2)), signal], axis=1)
    y = np.sin(300 * signal[:, 0]) + np.cos(300 * signal[:, 1])
    train, test = slice(0, 400), slice(400, None)
    errors = {}
    for scale in ("none", "median"):
        model = RVMRegressor(n_basis=200, part_scale=scale).fit(x[train], y[train], parts=[2, 2])
        errors[scale] = np.sqrt(np.mean((model.predict(x[test])[:, 0] - y[test]) ** 2))
        restored = RVMRegressor.from_arrays(model.get_params(), model.to_arrays())
        np.testing.assert_array_equal(restored.predict(x[test]), model.predict(x[test]))
    assert errors["median"] < 0.5 * errors["none"]
    with pytest.raises(ValueError, match="add up"):
        RVMRegressor(part_scale="median").fit(x, y, parts=[2, 3])


def test_kernels_of_each_part_alone_fit_an_additive_target_from_few_frames():
    # The target adds a function of part a and one of part b. 150 frames cover each part's
    # two dimensions densely but the four together sparsely: the whole descriptor's kernel
    # alone interpolates badly, a kernel of each part alone beside it adds what each says.
    rng = np.random.default_rng(7)
    x_train, x_test = rng.uniform(-1, 1, (150, 4)), rng.uniform(-1, 1, (300, 4))

    def target(x):
        return np.sin(2 * x[:, 0]) + np.cos(2 * x[:, 3])

    noisy = target(x_train) + rng.normal(0, 0.05, len(x_train))
    errors = {}
    for combine in ("product", "parts"):
        model = RVMRegressor(n_basis=100, part_scale="median", part_kernel=combine)
        model.fit(x_train, noisy, parts=[2, 2])
        errors[combine] = np.sqrt(np.mean((model.predict(x_test)[:, 0] - target(x_test)) ** 2))
        restored = RVMRegressor.from_arrays(model.get_params(), model.to_arrays())
        np.testing.assert_array_equal(restored.predict(x_test), model.predict(x_test))
    assert set(model.relevance_blocks_) == {0, 1, 2}  # parts' kernels are chosen
    assert errors["parts"] < 0.5 * errors["product"]
    with pytest.raises(ValueError, match="part_kernel"):
        RVMRegressor(part_kernel="max").fit(x_train, noisy)
