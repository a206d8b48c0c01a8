// `deltamap synth resample`: a stress stream of a query traverse, written as
// files beside its ground truth (index/stress.h says what each kind does).
#pragma once

#include <string>

#include "deltamap/base/status.h"
#include "deltamap/index/stress.h"

namespace deltamap::clients {

// Reads in_npy (frame j shows reference frame j), writes into out_dir:
//   query.npy            the stream's frames (float32, source dimension)
//   query_positions.npy  ground truth as positions: (reference frame, 0) per frame
//   ref_positions.npy    (i, 0) for each reference frame i < the source's rows
//   stress.json          kind, seed, frames, jumps (kidnap), stopped frames (stops)
// so `deltamap eval ... --ref-positions ref_positions.npy --query-positions
// query_positions.npy --radius 1` scores answers against it in frames.
// *summary: one line for the user; *made (optional): the stream written.
Status WriteStressStream(const std::string& in_npy, const index::StressOptions& o, const std::string& out_dir,
                         std::string* summary, index::StressStream* made = nullptr);

}  // namespace deltamap::clients
