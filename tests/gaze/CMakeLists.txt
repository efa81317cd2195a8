# One line per suite (reconstruct/gaze).
ensemble_test(belief_propagation_test SOURCES belief_propagation_test.cc LIBS ensemble_gaze)
ensemble_test(eye_centre_test SOURCES eye_centre_test.cc LIBS ensemble_gaze opencv_imgproc)
ensemble_test(face_area_test SOURCES face_area_test.cc LIBS ensemble_gaze ensemble_simulators LABELS slow SERIAL)
ensemble_test(frontal_image_test SOURCES frontal_image_test.cc LIBS ensemble_gaze ensemble_simulators LABELS slow SERIAL)
ensemble_test(eyeball_test SOURCES eyeball_test.cc LIBS ensemble_gaze)
ensemble_test(eye_centre_render_test SOURCES eye_centre_render_test.cc LIBS ensemble_gaze ensemble_simulators opencv_imgproc)
ensemble_test(eye_features_test SOURCES eye_features_test.cc LIBS ensemble_gaze ensemble_simulators opencv_imgproc LABELS slow)
