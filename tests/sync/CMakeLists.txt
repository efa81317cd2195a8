ensemble_test(sync_test SOURCES sync_test.cc LIBS ensemble_sync)
# SERIAL: it maps the box's pulses onto the host clock within 3 ms, which a loaded machine
# breaks (4.0 ms under ASan beside another test in a fresh-clone run; alone it passed 6 of 6).
ensemble_test(trigger_box_test SOURCES trigger_box_test.cc LIBS ensemble_sync ensemble_simulators
  SERIAL)
