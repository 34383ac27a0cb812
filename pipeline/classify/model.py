"""Activity models: the JSON file, the built-in models and prediction.

Built-in models (``--model NAME``):

- ``headmon-default`` (:data:`DEFAULT_MODEL`, used when no model is given): window-level
  naive Bayes over six simulated activities; how it is made is recorded in the file and in
  :mod:`headmon.classify.default_model`.
- ``thesis-table-5.1``: the thesis's walk/run Gaussians of Table 5.1, for features measured
  as the thesis's (its Table 5.2). Its walking period (264 ms) is half a walking step, while
  this detector's period is the whole step, so on a recording's own events it calls
  walking running; :func:`warn_if_thesis_features` says so in one line.

A model is a set of Gaussian classes (§2.4.1) over named features at one of two levels:

- ``level="event"``: features of the detected step events (the thesis's ``peak_mg`` and
  ``period_ms``). A window's evidence E is the set of its events. With
  ``aggregation="mean"`` (the thesis's, Table 5.2) the class density eq. (23) is evaluated
  at the *mean* feature vector of the window's events: this is how the thesis obtained
  ``p(E|run) = 2.0039e-11`` and ``p(E|walk) = 5.0956e-19`` for the six events of Table
  5.2 (their means, 604.95 mg and 483.3 ms, put into eq. 23 with the Table 5.1 supervised
  Gaussians give 2.0025e-11 and 5.0971e-19; the product of the six events' densities
  would be about 1e-69 and 1e-116 instead). With ``aggregation="sum"`` the window's
  log-likelihood is the sum over its events (events treated as independent, eq. 22 over
  events), which is sharper but over-confident. A window with no event gets the label
  ``unknown`` and NaN likelihoods.
- ``level="window"``: one feature vector per window (see :mod:`headmon.classify.features`).
  Features listed in ``log_features`` are used as natural logarithms (energies are closer
  to Gaussian on a log scale). A NaN feature is marginalised out for that window (the
  marginal of a Gaussian keeps the matching rows and columns of mean and covariance).

Posteriors follow eq. (20) with the model's priors; the label is the class with the largest
posterior, i.e. eq. (21) ``p(c|E) / p(c̄|E) >= 1`` for two classes.

The JSON file (``format: "headmon-activity-model"``, ``version: 1``) holds classes with
mean, covariance, prior and training count, the feature names and units, and the feature
extraction parameters; a file of another format or version is refused with a clear error.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from headmon.classify.features import LOG_FLOOR, EVENT_UNITS, WINDOW_UNITS, FeatureParams
from headmon.classify.gaussian import class_logliks, gaussian_logpdf, logsumexp
from headmon.errors import ConfigError, InputError
from headmon.jsonvalues import read_json

FORMAT = "headmon-activity-model"
VERSION = 1
UNKNOWN = "unknown"
DEFAULT_MODEL = "headmon-default"
BUILTIN = {name: Path(__file__).with_name(f"{name}.json") for name in (DEFAULT_MODEL, "thesis-table-5.1")}


@dataclass
class Model:
    """Gaussian activity model (see the module docstring)."""

    classes: list
    features: list
    means: np.ndarray            # (K, d), in feature units (log units for log_features)
    covs: np.ndarray             # (K, d, d)
    priors: np.ndarray           # (K,)
    level: str = "window"        # "event" | "window"
    covariance: str = "full"     # "full" (eq. 23) | "diag" (naive Bayes, eq. 22)
    aggregation: str = "mean"    # event level: "mean" (thesis Table 5.2) | "sum"
    log_features: list = field(default_factory=list)
    counts: list | None = None
    name: str = ""
    description: str = ""
    feature_params: dict = field(default_factory=lambda: asdict(FeatureParams()))
    training: dict = field(default_factory=dict)

    def __post_init__(self):
        self.means = np.atleast_2d(np.asarray(self.means, float))
        self.covs = np.asarray(self.covs, float).reshape(len(self.classes), len(self.features), len(self.features))
        self.priors = np.asarray(self.priors, float)
        if self.level not in ("event", "window"):
            raise ConfigError(f"model level must be 'event' or 'window', not {self.level!r}")
        if self.aggregation not in ("mean", "sum"):
            raise ConfigError(f"model aggregation must be 'mean' or 'sum', not {self.aggregation!r}")
        if self.covariance not in ("full", "diag"):
            raise ConfigError(f"model covariance must be 'full' or 'diag', not {self.covariance!r}")

    @property
    def params(self) -> FeatureParams:
        from dataclasses import fields

        known = {f.name for f in fields(FeatureParams)}
        return FeatureParams(**{k: v for k, v in self.feature_params.items() if k in known})

    def units(self):
        u = {**EVENT_UNITS, **WINDOW_UNITS}
        return {f: (f"log({u.get(f, '?')})" if f in self.log_features else u.get(f, "?")) for f in self.features}

    def marginal(self, keep) -> "Model":
        """The model over the features in ``keep`` only (their order kept), for a recording that
        cannot measure the others: an accelerometer-only device has no gyroscope features
        (:data:`headmon.classify.features.GYRO_FEATURES`).

        Exact marginalisation: the marginal of a Gaussian over a subset of its variables is the
        Gaussian with the matching entries of the mean and rows and columns of the covariance
        (eq. 23 on the sub-vector). For a diagonal-covariance (naive Bayes) model this is
        simply eq. (22) with the dropped features' factors p(x_i|c) left out of the product,
        so the remaining features' evidence is weighed exactly as in the full model; the
        priors (eq. 20) are unchanged. What is lost is the dropped features' information,
        not correctness: classes they alone told apart become harder to separate."""
        idx = [j for j, f in enumerate(self.features) if f in set(keep)]
        if not idx:
            raise InputError(f"model {self.name or '(unnamed)'} has none of the features {', '.join(keep)}: "
                             f"it needs {', '.join(self.features)}; train a model on the features this "
                             "recording has")
        ix = np.asarray(idx)
        return Model(classes=list(self.classes), features=[self.features[j] for j in idx],
                     means=self.means[:, ix], covs=self.covs[:, ix][:, :, ix], priors=self.priors.copy(),
                     level=self.level, covariance=self.covariance, aggregation=self.aggregation,
                     log_features=[f for f in self.log_features if f in set(keep)], counts=self.counts,
                     name=self.name, description=self.description, feature_params=dict(self.feature_params),
                     training=dict(self.training, marginal_of=list(self.features)))

    # -- JSON ---------------------------------------------------------------------------
    def to_dict(self):
        return {
            "format": FORMAT, "version": VERSION, "name": self.name, "description": self.description,
            "level": self.level, "covariance": self.covariance, "aggregation": self.aggregation,
            "features": list(self.features), "log_features": list(self.log_features),
            "units": self.units(), "feature_params": dict(self.feature_params),
            "classes": [
                {"name": c, "prior": float(self.priors[k]), "mean": self.means[k].tolist(),
                 "cov": self.covs[k].tolist(),
                 **({"count": int(self.counts[k])} if self.counts is not None else {})}
                for k, c in enumerate(self.classes)],
            "training": self.training,
        }

    @classmethod
    def from_dict(cls, d, where="model"):
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise InputError(f"{where}: not a headmon activity model (expected \"format\": \"{FORMAT}\"); "
                             f"train one with `headmon classify train` or use the built-in --model {DEFAULT_MODEL}")
        if d.get("version") != VERSION:
            raise InputError(f"{where}: activity model version {d.get('version')!r} is not supported by this "
                             f"headmon (it reads version {VERSION}); retrain it with `headmon classify train`")
        try:
            cl = d["classes"]
            return cls(
                classes=[c["name"] for c in cl], features=list(d["features"]),
                # lists, made arrays (and checked) by __post_init__, after every other field is read
                means=cast(np.ndarray, [c["mean"] for c in cl]), covs=cast(np.ndarray, [c["cov"] for c in cl]),
                priors=cast(np.ndarray, [c["prior"] for c in cl]),
                level=d.get("level", "window"), covariance=d.get("covariance", "full"),
                aggregation=d.get("aggregation", "mean"), log_features=list(d.get("log_features", [])),
                counts=[c["count"] for c in cl] if all("count" in c for c in cl) else None,
                name=d.get("name", ""), description=d.get("description", ""),
                feature_params={**asdict(FeatureParams()), **d.get("feature_params", {})},
                training=d.get("training", {}))
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{where}: malformed activity model ({type(e).__name__}: {e})") from e

    def save(self, path):
        """Write the model JSON atomically (temporary file beside ``path``, then rename)."""
        from headmon.mcapio import atomic_path
        text = json.dumps(self.to_dict(), indent=1) + "\n"
        with atomic_path(path) as tmp:
            Path(tmp).write_text(text)


def load_model(spec) -> Model:
    """A :class:`Model` from a JSON path or a built-in name (:data:`BUILTIN`)."""
    if isinstance(spec, Model):
        return spec
    name = str(spec)
    path = BUILTIN.get(name, Path(name))
    if not path.exists():
        raise InputError(f"model {name!r}: no such file, and not a built-in model ({', '.join(BUILTIN)})")
    d = read_json(path, "model JSON file", hint=f"; --model takes a model JSON file (from `headmon classify train`) "
                  f"or a built-in model ({', '.join(BUILTIN)})")
    return Model.from_dict(d, where=str(path) if name not in BUILTIN else name)


def thesis_table_5_1() -> Model:
    """The walk/run Gaussians of the thesis's Table 5.1 (supervised column)."""
    return load_model("thesis-table-5.1")


def warn_if_thesis_features(model: Model, where: str):
    """One-line warning when a model made for the thesis's features (``training`` has
    ``"thesis_features": true``, as ``thesis-table-5.1``) labels a recording's own events."""
    import warnings

    from headmon.errors import HeadmonWarning

    if isinstance(model.training, dict) and model.training.get("thesis_features"):
        warnings.warn(f"{where}: model {model.name or 'thesis-table-5.1'} is for features measured as the thesis's "
                      "(Table 5.2; its walking period is half a step), so on a recording it calls walking 'run'; "
                      f"use the default model {DEFAULT_MODEL} or one from `headmon classify train`",
                      HeadmonWarning, stacklevel=3)


# -- prediction ---------------------------------------------------------------------------
def _matrix(model: Model, table: dict, what: str):
    missing = [f for f in model.features if f not in table]
    if missing:
        has = sorted(table)
        shown = ", ".join(has[:12]) + (f", ... ({len(has)} columns)" if len(has) > 12 else "")
        raise InputError(f"{what} lacks the model's feature(s) {', '.join(missing)} (has: "
                         f"{shown}); compute them or use a model trained on these features")
    X = np.column_stack([np.asarray(table[f], float) for f in model.features]) if len(table[model.features[0]]) \
        else np.empty((0, len(model.features)))
    for j, f in enumerate(model.features):
        if f in model.log_features:
            X[:, j] = np.log(np.maximum(X[:, j], LOG_FLOOR))
    return X


def _marginal_logliks(model: Model, X):
    """(N, K) log-likelihoods, marginalising NaN features per row."""
    N, d = X.shape
    out = np.full((N, len(model.classes)), np.nan)
    nanmask = np.isnan(X)
    patterns, inv = np.unique(nanmask, axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    for p, pat in enumerate(patterns):
        rows = np.flatnonzero(inv == p)
        keep = ~pat
        if not keep.any():
            continue
        Xs = X[np.ix_(rows, keep)]
        out[rows] = class_logliks(Xs, model.means[:, keep], model.covs[:, keep][:, :, keep])
    return out


def _window_table(windows: dict | None) -> dict:
    """The window feature table a window-level model reads; InputError without one."""
    if windows is None:
        raise InputError("a window-level model needs the window feature table (its features per window), "
                         "not only detected events")
    return windows


def window_logliks(model: Model, windows: dict | None = None, events: dict | None = None, n_windows=None):
    """(W, K) class log-likelihoods ``log p(E|c)`` of each window's evidence.

    Window-level models read the features from ``windows``; event-level models from
    ``events`` (which needs a ``window`` column) with the model's aggregation.
    """
    if model.level == "window":
        X = _matrix(model, _window_table(windows), "window feature table")
        return _marginal_logliks(model, X)
    if events is None:
        raise InputError("an event-level model needs the detected events (peak_mg, period_ms per event)")
    if "window" not in events:
        raise InputError("the event table lacks the `window` column that assigns events to windows")
    X = _matrix(model, events, "event table")
    w = np.asarray(events["window"], dtype=np.int64)
    if n_windows is None:
        n_windows = int(w.max()) + 1 if w.size else 0
    ok = (w >= 0) & np.all(np.isfinite(X), axis=1)
    X, w = X[ok], w[ok]
    K = len(model.classes)
    out = np.full((n_windows, K), np.nan)
    cnt = np.bincount(w, minlength=n_windows)
    has = cnt > 0
    if model.aggregation == "mean":
        sums = np.stack([np.bincount(w, weights=X[:, j], minlength=n_windows) for j in range(X.shape[1])], axis=1)
        xm = sums[has] / cnt[has, None]
        out[has] = class_logliks(xm, model.means, model.covs)
    else:
        ll = class_logliks(X, model.means, model.covs)
        for k in range(K):
            out[:, k] = np.where(has, np.bincount(w, weights=ll[:, k], minlength=n_windows), np.nan)
    return out


def decide(model: Model, loglik):
    """Posteriors (eq. 20) and labels (eq. 21) from (W, K) log-likelihoods."""
    lp = loglik + np.log(model.priors)
    ok = np.all(np.isfinite(lp), axis=1)
    post = np.full(lp.shape, np.nan)
    if ok.any():
        post[ok] = np.exp(lp[ok] - logsumexp(lp[ok], axis=1, keepdims=True))
    labels = np.array([UNKNOWN] * lp.shape[0], dtype=object)
    if ok.any():
        labels[ok] = np.asarray(model.classes, dtype=object)[np.argmax(lp[ok], axis=1)]
    return post, labels


#: a window is outside the model when under every class its log-likelihood is below that class's
#: lowest IN_MODEL_QUANTILE of its own (training) data: Mahalanobis^2 beyond chi^2_d(1 - q)
IN_MODEL_QUANTILE = 0.001


def in_model(model: Model, windows: dict | None = None, events: dict | None = None, n_windows=None, ll=None):
    """(W,) bool: the window's evidence is like something the model was trained on (issue 25;
    the activities table's ``in_model`` column, counted in its metadata and the command's line).

    A class's Gaussian puts ``IN_MODEL_QUANTILE`` (0.1 %) of its own data below the
    log-likelihood ``-(d log 2 pi + log|S| + chi2_d(0.999)) / 2``; a window below that under
    every class (a foot, a drone, a 15 Hz headset for a model of heads) is out of the model.
    Windows with a missing feature and event-level sums are not judged (True). ``ll``: the
    windows' :func:`window_logliks` when the caller has them (:func:`predict` does), so the
    classifier's core step is not run twice."""
    from scipy.stats import chi2

    if ll is None:
        ll = window_logliks(model, windows, events, n_windows)
    if model.level == "window":
        X = _matrix(model, _window_table(windows), "window feature table")
        judged = np.all(np.isfinite(X), axis=1)
    else:
        if model.aggregation != "mean":
            return np.ones(len(ll), bool)
        judged = None
    d = len(model.features)
    logdet = np.array([np.linalg.slogdet(c)[1] for c in model.covs])
    floor = -0.5 * (d * np.log(2 * np.pi) + logdet + chi2.ppf(1 - IN_MODEL_QUANTILE, d))
    with np.errstate(invalid="ignore"):
        ok = np.any(ll >= floor, axis=1) | ~np.all(np.isfinite(ll), axis=1)
    return ok if judged is None else ok | ~judged


def predict(model: Model, windows: dict | None = None, events: dict | None = None, n_windows=None,
            smooth=0) -> dict:
    """Classify windows: returns a dict of columns, one row per window.

    Columns: ``window``, ``t_start_ns``/``t_end_ns`` (if in ``windows``), ``label``,
    ``loglik_<class>`` (natural log of p(E|class)), ``posterior_<class>`` and the window
    features (for event-level models also ``n_events`` and the events' feature means).
    With ``smooth`` > 0 ``label`` is the majority over +-smooth windows
    (:func:`smooth_labels`) and ``label_raw`` the window's own decision.
    """
    if windows is not None and n_windows is None:
        n_windows = len(windows["window"])
    ll = window_logliks(model, windows, events, n_windows)
    post, labels = decide(model, ll)
    # flagged, not relabelled: real head recordings lie as far from the simulated training data of
    # headmon-default as a foot does (measured: eargait's walking windows reach Mahalanobis^2 160,
    # a synthetic foot 120), so the label stays the model's best guess and in_model says how far
    # to trust it
    inside = in_model(model, windows, events, n_windows, ll=ll)
    out = {}
    if windows is not None:
        out.update({k: windows[k] for k in ("window", "t_start_ns", "t_end_ns") if k in windows})
    else:
        out["window"] = np.arange(ll.shape[0], dtype=np.int64)
    if smooth and smooth > 0:
        ts = windows.get("t_start_ns") if windows is not None else None
        te = windows.get("t_end_ns") if windows is not None else None
        out["label"] = smooth_labels(labels.astype(str), int(smooth), ts, te)
        out["label_raw"] = labels.astype(str)
    else:
        out["label"] = labels.astype(str)
    out["in_model"] = inside
    for k, c in enumerate(model.classes):
        out[f"loglik_{c}"] = ll[:, k]
    for k, c in enumerate(model.classes):
        out[f"posterior_{c}"] = post[:, k]
    if windows is not None:
        for k, v in windows.items():
            if k not in out:
                out[k] = v
    elif model.level == "event":
        assert events is not None   # window_logliks refused an event-level model without them
        w = np.asarray(events["window"], dtype=np.int64)
        ok = w >= 0
        cnt = np.bincount(w[ok], minlength=ll.shape[0])
        out["n_events"] = cnt
        for f in model.features:
            s = np.bincount(w[ok], weights=np.asarray(events[f], np.float64)[ok], minlength=ll.shape[0])
            with np.errstate(invalid="ignore", divide="ignore"):
                out[f"{f}_mean"] = np.where(cnt > 0, s / np.maximum(cnt, 1), np.nan)
    return out


def predict_table(model: Model, table: dict, where: str = "feature table") -> dict:
    """Classify a feature table given directly (``--features FILE.csv``).

    ``table``: columns ``window`` plus the model's features; one row per event for an
    event-level model, one row per window for a window-level model. Window numbers may be
    any integers; the output has one row per distinct window, in ascending order.
    """
    if "window" not in table:
        raise InputError(f"{where} lacks the `window` column (one row per event, `window` says which "
                         f"evidence window it belongs to; has: {', '.join(sorted(table)) or 'no columns'})")
    _matrix(model, table, where)  # checks names first
    wid = np.asarray(table["window"])
    uniq, inv = np.unique(wid, return_inverse=True)
    if model.level == "event":
        ev = {f: np.asarray(table[f], float) for f in model.features}
        ev["window"] = inv.reshape(-1).astype(np.int64)
        out = predict(model, None, ev, n_windows=uniq.size)
    else:
        if uniq.size != wid.size:
            raise InputError("a window-level model needs one row per window, but `window` repeats")
        order = np.argsort(wid, kind="stable")
        win = {f: np.asarray(table[f], float)[order] for f in table if f != "window"}
        win["window"] = wid[order]
        out = predict(model, win, None)
    out["window"] = uniq
    return out


def likelihood_ratio(model: Model, events: dict, num: str, den: str, window=0):
    """``p(E|num) / p(E|den)`` for one window, the thesis's f_b of eq. (21) with equal priors."""
    ll = window_logliks(model, None, events)
    k = {c: i for i, c in enumerate(model.classes)}
    return float(np.exp(ll[window, k[num]] - ll[window, k[den]]))


__all__ = ["Model", "load_model", "thesis_table_5_1", "warn_if_thesis_features", "DEFAULT_MODEL", "BUILTIN",
           "predict", "predict_table", "window_logliks",
           "decide", "likelihood_ratio", "gaussian_logpdf", "FORMAT", "VERSION", "UNKNOWN", "in_model",
           "IN_MODEL_QUANTILE"]


def smooth_labels(labels, k, t_start_ns=None, t_end_ns=None):
    """Majority (mode) filter over each window and its ``k`` neighbours on either side.

    Activities last longer than one evidence window; a window whose label differs from
    most of its neighbours (a head turn in the middle of a walk) takes theirs. Ties keep
    the window's own label; ``unknown`` windows count like any label. With ``t_start_ns``
    and ``t_end_ns`` the filter does not reach across gaps between windows. ``k=0`` returns
    the labels unchanged.
    """
    labels = np.asarray(labels).astype(str)
    if k <= 0 or labels.size == 0:
        return labels
    names, code = np.unique(labels, return_inverse=True)
    code = code.reshape(-1)
    W, K = labels.size, names.size
    seg = np.zeros(W, dtype=np.int64)
    if t_start_ns is not None and t_end_ns is not None and W > 1:
        ts = np.asarray(t_start_ns)
        hop = np.median(np.diff(ts))
        seg[1:] = np.cumsum(np.diff(ts) > 1.5 * hop)
    onehot = np.zeros((W + 1, K))
    onehot[np.arange(1, W + 1), code] = 1.0
    cs = np.cumsum(onehot, axis=0)  # cs[i] = counts of windows [0, i)
    idx = np.arange(W)
    # segment bounds
    first = np.searchsorted(seg, seg, side="left")
    last = np.searchsorted(seg, seg, side="right")
    lo = np.maximum(idx - k, first)
    hi = np.minimum(idx + k + 1, last)
    counts = cs[hi] - cs[lo]
    counts[idx, code] += 0.5  # ties: keep own label
    return names[np.argmax(counts, axis=1)]
