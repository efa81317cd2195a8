# One line per suite (reconstruct/gaze).
ensemble_test(belief_propagation_test SOURCES belief_propagation_test.cc LIBS ensemble_gaze)
ensemble_test(face_area_test SOURCES face_area_test.cc LIBS ensemble_gaze ensemble_simulators LABELS slow SERIAL)
ensemble_test(eyeball_test SOURCES eyeball_test.cc LIBS ensemble_gaze)
