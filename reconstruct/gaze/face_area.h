// The 3D face area M_f (the paper's Section 3.1.1): 2D face detections in every view, voted onto
// the actor's mesh, so that a detection only one camera makes (a false positive) finds no support.
//
//   mesh ──UpperBodyRegions──► per actor-sized cluster, the vertices near its top
//        ──per camera: the region's image box, scaled so that a face is ~48 px──► Haar cascade
//        ──each front-facing vertex inside a detection gets that camera's vote──► voted vertices
//        ──connected components with enough votes──► FaceArea (vertices, centre, direction)
//
// The cascades are OpenCV's (Debian's opencv-data); nothing is downloaded.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera_model.h"
#include "core/mesh.h"
#include "core/status.h"

namespace cv {
class CascadeClassifier;
}

namespace ensemble::gaze {

// One calibrated view of a frame set: the camera and its image (CV_8UC3 RGB, or CV_8UC1 grey).
struct GazeView {
  Camera camera;
  cv::Mat image;
};

struct FaceAreaOptions {
  // OpenCV cascade files tried in order; each detection of any of them votes. Relative paths
  // are looked up in the opencv-data directory (/usr/share/opencv4).
  // Profile cascades find faces turned one way only: `mirrored_too` runs them on the mirrored
  // crop as well, for the other way.
  struct Cascade {
    std::string file;
    bool mirrored_too = false;
  };
  std::vector<Cascade> cascades = {{"haarcascades/haarcascade_frontalface_alt2.xml", false},
                                   {"haarcascades/haarcascade_profileface.xml", true}};
  double cascade_scale_step = 1.05;
  int cascade_min_neighbours = 2;
  // Each crop is scaled so that a face of `face_width_m` at the region's depth spans
  // `detect_face_px` (Haar's 20 px window misses the 25 px faces of a UXGA camera 6 m away;
  // larger faces only cost time), magnified at most `max_magnification` times.
  double face_width_m = 0.15;
  double detect_face_px = 48;
  double max_magnification = 4;
  // Detections are kept between these multiples of that expected face size: a box much larger
  // or smaller than a face at the head's distance is not one.
  double min_box_scale = 0.6;
  double max_box_scale = 1.5;
  // Upper-body regions: vertices within `upper_band_m` of their cluster's top; clusters are
  // joined on a horizontal grid of `cluster_cell_m` cells.
  double upper_band_m = 0.7;
  double cluster_cell_m = 0.1;
  // A vertex is in M_f when at least `min_votes` cameras, and `min_vote_fraction` of those that
  // see it within `max_view_obliquity_deg` of its normal, put it inside a face detection (the
  // cascades find no face seen more obliquely, so those views neither vote nor count).
  int min_votes = 2;
  double min_vote_fraction = 0.4;
  double max_view_obliquity_deg = 50;
  // A face area smaller than this (m²) is a stray patch, not a face.
  double min_face_area_m2 = 0.004;
  // With hints (faces of a recent frame), a region holding a hint is searched only within
  // `hint_radius_m` of it (a head moves centimetres between frames; a face missed there is
  // searched for in full), and only in views within `hint_max_view_deg` of its direction (the
  // cascades find no face seen from further round). 0.15 m searches a box two faces wide: 57 %
  // of the time of 0.25 m's, every face still found (face_area_bench --track).
  double hint_radius_m = 0.15;
  double hint_max_view_deg = 90;

  Status Validate() const;
};

// One 2D detection, in full-image pixels, and whether the vote kept it.
struct FaceDetection2d {
  int view = 0;  // index into the views
  cv::Rect2d box_px;
  bool supported = false;  // some of its vertices ended up in a face area
};

// A face area on the mesh.
struct FaceArea {
  std::vector<std::uint32_t> vertices;  // indices into the mesh
  Eigen::Vector3d centre_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction_in_world = Eigen::Vector3d::UnitX();  // area-weighted mean normal
  double area_m2 = 0;
  int supporting_views = 0;  // views with a detection on it
};

struct FaceAreaResult {
  std::vector<FaceArea> faces;  // largest first
  std::vector<FaceDetection2d> detections;
  int views_searched = 0;  // views in which some upper-body region was in the image
  bool hinted = false;     // the hints' search found every hinted face (no full search needed)
};

// Where a face was on a recent frame, to search near it (FaceAreaFinder::Find).
struct FaceHint {
  Eigen::Vector3d centre_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction_in_world = Eigen::Vector3d::UnitX();
  // Its symmetry plane then, where one was found (GazeEstimator searches the next one near it):
  // the normal, to the actor's left, and a point on it; a zero normal where none was.
  Eigen::Vector3d symmetry_normal_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d symmetry_point_in_world = Eigen::Vector3d::Zero();
};
std::vector<FaceHint> HintsFrom(const std::vector<FaceArea>& faces);

// Detects faces with the options' cascades (loaded once; reusable across frames, not across
// threads at the same time: OpenCV's CascadeClassifier keeps state).
class FaceAreaFinder {
 public:
  static Result<FaceAreaFinder> Create(const FaceAreaOptions& options);

  // Face areas of `mesh` (world frame, outward normals) seen by `views`. No face is a valid
  // answer (an empty result), not an error; a mesh without faces or a view without pixels is.
  // With `hints`, regions near a hint are searched only around it (regions without one in
  // full); when a hinted face is not found there, the whole frame is searched again, so a hint
  // saves time but never loses a face. The votes count every view that sees a vertex, searched
  // or not: a view left out is one the cascades would find no face in.
  Result<FaceAreaResult> Find(const TriangleMesh& mesh, const std::vector<GazeView>& views,
                              const std::vector<FaceHint>& hints = {});

  const FaceAreaOptions& options() const { return options_; }

 private:
  FaceAreaFinder() = default;
  FaceAreaOptions options_;
  std::vector<std::shared_ptr<cv::CascadeClassifier>> cascades_;
};

// Area-weighted vertex normals of a mesh (unit, outward for counter-clockwise faces).
std::vector<Eigen::Vector3f> VertexNormals(const TriangleMesh& mesh);

// Clusters of the mesh's vertices that stand apart on the floor plane (an actor each, or two
// actors in contact as one), each reduced to its vertices within `upper_band_m` of its top.
std::vector<std::vector<std::uint32_t>> UpperBodyRegions(const TriangleMesh& mesh,
                                                         double upper_band_m,
                                                         double cluster_cell_m);

}  // namespace ensemble::gaze
