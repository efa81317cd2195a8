// Studio calibrations in other tools' formats: Middlebury's multi-view `*_par.txt` (import and
// export) and COLMAP's sparse-model text files (export).
//
// Middlebury `*_par.txt` (the multi-view stereo data sets, e.g. dinoSparseRing):
//
//   16                                        the image count N
//   dinoSR0001.png k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3
//   ...                                       one line per image, N in all
//
// K and R are row-major, and the image's projection matrix is P = K [R | t]: R and t map world
// points into the camera frame (cam_from_world), which is OpenCV's (x right, y down, z forward).
// The format holds no image size and no lens distortion.
//
// COLMAP text model (a directory; https://colmap.github.io/format.html):
//   cameras.txt   CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]   (OPENCV: fx fy cx cy k1 k2 p1 p2;
//                                                          FULL_OPENCV: ... k3 k4 k5 k6)
//   images.txt    IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then a line of 2D points
//                 (quaternion, Hamilton convention, and translation of cam_from_world)
//   points3D.txt  3D points (none: an exported calibration has no structure)
//
// Pixel conventions: where the centre of the top-left pixel lies.
// - Ensemble (and OpenCV): at (0, 0); the top-left pixel covers [-0.5, 0.5]² (docs/conventions.md).
// - Middlebury: its README says only "The image origin is top-left, with x increasing
//   horizontally, y vertically"; it does not say where a pixel's centre is. K is read and
//   written unchanged, i.e. taken to follow OpenCV's convention (centre of the top-left pixel
//   at (0, 0)).
// - COLMAP: "the upper left image corner has coordinate (0, 0) and the center of the upper left
//   most pixel has coordinate (0.5, 0.5)" (COLMAP's doc/database.rst). The export therefore
//   writes cx + 0.5 and cy + 0.5; focal lengths and distortion are the same in both.
//
// Numbers are written in the shortest form that reads back to the same double, so a written file
// reads back exactly.
#pragma once

#include <string>
#include <vector>

#include "core/calibration_io.h"
#include "core/status.h"

namespace ensemble::calib {

// A calibration read from another tool's file, with the image each camera belongs to.
struct ImportedCalibration {
  // Camera ids 0..N-1 in the file's order; zero lens distortion (k1 k2 p1 p2 k3 all 0).
  StudioCalibration calibration;
  // The file's image name of each camera, in the same order ("dinoSR0001.png").
  std::vector<std::string> image_names;
};

// Reads a Middlebury `*_par.txt`. The format holds no image size: when width_px and height_px are
// both 0, each camera's size is read from its image next to the par file (the PNG header, else
// the decoded image); when they are given, every camera gets that size.
//
// Errors name the file and line: a wrong field count, a field that is not a finite number, a K
// that is not upper-triangular with positive focal lengths, a skewed K (Ensemble's camera model
// has no skew), an R that is not a rotation (farther than 1e-6 from the nearest rotation in the
// Frobenius norm, or a reflection), an image count that does not match the lines, and an image
// whose size cannot be read (pass the size instead).
//
// An R within 1e-6 of a rotation is replaced by that nearest rotation; K and t are kept as the
// file gives them, so the projection moves by about that much: dinoSparseRing's R are all 9.8e-7
// from a rotation, and its imported cameras reproduce its P to 1.3e-3 px (4e-7 rad);
// templeSparseRing's are 1e-15 off, and its cameras reproduce P to 1e-9 relative.
Result<ImportedCalibration> ReadMiddleburyPar(const std::string& path, int width_px = 0,
                                              int height_px = 0);

// Writes a Middlebury `*_par.txt`: one line per camera, in calibration order, named by
// `image_names` (one per camera; empty means "cam<id>.png"). Names must not contain whitespace.
// The format has no lens distortion: a camera with non-zero distortion is refused unless
// `drop_distortion`, which writes its pinhole part only (correct for undistorted images).
Status WriteMiddleburyPar(const StudioCalibration& calibration,
                          const std::vector<std::string>& image_names, const std::string& path,
                          bool drop_distortion);

// Writes a COLMAP text model into `dir` (created if missing; cameras.txt, images.txt and
// points3D.txt there are replaced): one COLMAP camera and one image per Ensemble camera, both with
// id = camera id + 1 (COLMAP ids start at 1), named by `image_names` (one per camera, unique, no
// whitespace; empty means "cam<id>.png"). The model is OPENCV when k3..k6 are zero, else
// FULL_OPENCV; the principal point is shifted by +0.5 px to COLMAP's pixel convention (above).
Status WriteColmapText(const StudioCalibration& calibration,
                       const std::vector<std::string>& image_names, const std::string& dir);

}  // namespace ensemble::calib
