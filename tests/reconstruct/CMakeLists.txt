# One line per suite.
ensemble_test(silhouette_mask_test SOURCES silhouette_mask_test.cc LIBS ensemble_reconstruct)
ensemble_test(visual_hull_test SOURCES visual_hull_test.cc LIBS ensemble_reconstruct ensemble_simulators)
