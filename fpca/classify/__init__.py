"""Classification in functional-PC score space: k-means groups (a motion taxonomy) and recognition.

``kmeans``: k-means for several k and the hierarchy of groups across k; class centroids.
``features``: featurizers that learn the features from the training trials of each split only
(precomputed scores, the final-pose PCA baseline).
``protocols``: nearest-class-centroid recognition (scikit-learn ``NearestCentroid``) under the thesis's
protocols: seen class, unseen class, k-fold cross-validation.
``tables``: the recognition table and confusion matrices as text.
``trial``: the class of one trial against a kernel set (the nearest-centroid classifier a build stores).
"""

from fpca.classify.features import Featurizer, final_pose_features, precomputed_featurizer
from fpca.classify.kmeans import KMeansHierarchy, class_centroids, cluster_scores, fit_kmeans
from fpca.classify.protocols import (
    NearestClassCentroid,
    ProtocolResult,
    evaluate_recognition,
    kfold_recognition,
    seen_class_recognition,
    unseen_class_recognition,
)
from fpca.classify.tables import confusion_text, recognition_table
from fpca.classify.trial import Classification, classify_frames, fit_classifier, trial_scores

__all__ = [
    "Classification",
    "Featurizer",
    "KMeansHierarchy",
    "NearestClassCentroid",
    "ProtocolResult",
    "class_centroids",
    "classify_frames",
    "cluster_scores",
    "confusion_text",
    "evaluate_recognition",
    "final_pose_features",
    "fit_classifier",
    "fit_kmeans",
    "kfold_recognition",
    "precomputed_featurizer",
    "recognition_table",
    "seen_class_recognition",
    "trial_scores",
    "unseen_class_recognition",
]
