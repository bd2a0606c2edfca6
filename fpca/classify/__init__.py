"""Classification in functional-PC score space: k-means groups (a motion taxonomy) and recognition.

``kmeans``: k-means for several k and the hierarchy of groups across k; class centroids.
``recognition``: nearest-class-centroid recognition under the thesis's protocols (seen class, unseen
class, k-fold cross-validation), with features learned from the training trials of each split.
"""

from fpca.classify.kmeans import KMeansHierarchy, class_centroids, cluster_scores, fit_kmeans
from fpca.classify.recognition import (
    Featurizer,
    NearestClassCentroid,
    ProtocolResult,
    confusion_text,
    evaluate_recognition,
    final_pose_features,
    kfold_recognition,
    precomputed_featurizer,
    recognition_table,
    seen_class_recognition,
    unseen_class_recognition,
)

__all__ = [
    "Featurizer",
    "KMeansHierarchy",
    "NearestClassCentroid",
    "ProtocolResult",
    "class_centroids",
    "cluster_scores",
    "confusion_text",
    "evaluate_recognition",
    "final_pose_features",
    "fit_kmeans",
    "kfold_recognition",
    "precomputed_featurizer",
    "recognition_table",
    "seen_class_recognition",
    "unseen_class_recognition",
]
