"""The rows tools/run_suite.py can run: each name's config and extra overrides (VARIANTS) and its
label in the report (LABELS). A row keeps its meaning once runs of it are in docs/results.md: add
new rows rather than change one."""

# override groups the later rows share: A5-map-bend-late's (L_LI in the BA only, the bend from tracking
# iteration 50), the keyframe gap, the final retrack
_MAP_BEND_LATE = ["loss.event_in_tracking=false", "blur.motion_model=quadratic", "tracking.bend_start_iter=50"]
_GAP, _RETRACK, _COVER = "keyframes.max_frame_gap=3", "tracking.final_retrack=true", "keyframes.min_coverage=0.9"
_LAST = "keyframes.last_frame=true"  # the run's last frame a keyframe: no scored frame after the map stops
_RETRACK_EVT = "tracking.retrack_event_loss=true"
# the best form measured (configs/best.yaml): the above with L_LI in the retrack, at lambda_evt 0.5
_BEST = [*_MAP_BEND_LATE, _GAP, _RETRACK, _RETRACK_EVT, "loss.lambda_evt=0.5"]
# the final refinement (poses fixed) without L_LI: +0.31 dB on the harsh sequences at the same ATE
# (section 1, forty-fifth session); with it, configs/best.yaml since that session
_PHOTOREF = "mapping.final_refine_event_loss=false"
# the final retrack re-localises the keyframes too (reported poses only): 0.03-0.79 cm less keyframe ATE
# in all 12 runs of the best form and A5 over two seeds (section 1, fiftieth session)
_KFR = "tracking.final_retrack_keyframes=true"
# BA over every keyframe's poses and the map before the final refinement: 11 of 12 runs less keyframe ATE,
# 12 of 12 more PSNR (+0.22-0.75 dB) for the best form and A5 over two seeds (section 1, fifty-first session)
_GBA = "mapping.final_ba_iters=100"
# 300 of them: A5 less keyframe ATE and more PSNR in 5 of 5 paired runs (H100, fifty-second session); the
# whole ladder at 300 on one H200 (fifty-third): A5 -67 % / +2.46 dB against A0, the best form -70 % / +3.04
_GBA300 = "mapping.final_ba_iters=300"
_MARGIN = "mapping.seed_margin=0.05"  # seeds 5 % past each image edge (not in the paper or MonoGS)
VARIANTS = {  # row name -> (config, extra overrides)
    "A0": ("ablation/a0.yaml", []),
    "A1": ("ablation/a1.yaml", []),
    "A2": ("ablation/a2.yaml", []),
    "A3": ("ablation/a3.yaml", []),
    "A4": ("ablation/a4.yaml", []),
    "A5": ("ablation/a5.yaml", []),
    # the upper bound: sharp frames hold no blur to model, and events spanning an exposure would contradict
    # a sharp image, so the sharp-input row runs the single-pose system (A0) on the ground-truth frames
    "sharp": ("ablation/a0.yaml", ["system.input=sharp"]),
    # optional rows (not in the default --variants): L_LI in the window BA only, not in the tracker
    # (docs/results.md section 5: on the CPU the tracker's event term cost ATE and PSNR)
    "A2-map": ("ablation/a2.yaml", ["loss.event_in_tracking=false"]),
    "A3-map": ("ablation/a3.yaml", ["loss.event_in_tracking=false"]),
    "A4-map": ("ablation/a4.yaml", ["loss.event_in_tracking=false"]),
    "A5-map": ("ablation/a5.yaml", ["loss.event_in_tracking=false"]),
    # L_LI in the tracker only: events for the motion inside the exposures, the map from the photometric
    # loss (docs/results-log.md section 1, eleventh session: the event term costs the map at the true poses)
    "A2-track": ("ablation/a2.yaml", ["loss.event_in_mapping=false"]),
    "A5-track": ("ablation/a5.yaml", ["loss.event_in_mapping=false"]),
    # L_LI in the window BA moves the keyframes' exposure poses only, not the Gaussians (mapping.event_moves)
    "A2-bapose": ("ablation/a2.yaml", ["mapping.event_moves=poses"]),
    "A5-bapose": ("ablation/a5.yaml", ["mapping.event_moves=poses"]),
    # ... the poses and the Gaussians' geometry, not their colour (section 1, fourteenth session)
    "A2-geometry": ("ablation/a2.yaml", ["mapping.event_moves=geometry"]),
    "A5-geometry": ("ablation/a5.yaml", ["mapping.event_moves=geometry"]),
    # L_LI in the tracker moves only the motion inside the exposure (tracking.event_moves, section 5)
    "A2-span": ("ablation/a2.yaml", ["tracking.event_moves=span"]),
    "A5-span": ("ablation/a5.yaml", ["tracking.event_moves=span"]),
    # L_LI per sub-frame bin (the default before the tenth session: the eighth session's table)
    "A2-interval": ("ablation/a2.yaml", ["events.li_window=interval"]),
    "A5-interval": ("ablation/a5.yaml", ["events.li_window=interval"]),
    # L_LI at the sensor's resolution in downscaled runs (events.li_resolution, section 1)
    "A2-sensor": ("ablation/a2.yaml", ["events.li_resolution=sensor"]),
    "A5-sensor": ("ablation/a5.yaml", ["events.li_resolution=sensor"]),
    # L_LI at each exposure's fitted contrast threshold (events.li_gain: fitted, events/loss.py)
    "A2-gain": ("ablation/a2.yaml", ["events.li_gain=fitted"]),
    "A5-gain": ("ablation/a5.yaml", ["events.li_gain=fitted"]),
    # L_photo alone for the first half of the paper's 100 tracking iterations, then eq. 10 (the tracker
    # reaches the photometric basin before L_LI's pull; docs/results-log.md section 1, twenty-third session)
    "A2-late": ("ablation/a2.yaml", ["tracking.event_start_iter=50"]),
    "A5-late": ("ablation/a5.yaml", ["tracking.event_start_iter=50"]),
    # a third pose per exposure, the path bent through it (blur.motion_model, not in the paper; section 1,
    # thirty-second session: under a shake the true path curves off eq. 2's geodesic)
    "A1-bend": ("ablation/a1.yaml", ["blur.motion_model=quadratic"]),
    "A5-bend": ("ablation/a5.yaml", ["blur.motion_model=quadratic"]),
    "A5-map-bend": ("ablation/a5.yaml", ["loss.event_in_tracking=false", "blur.motion_model=quadratic"]),
    # ... with the bend held at zero for the first half of the tracker's iterations (the exposure poses
    # settle first: against the true map the free bend took a wrong curve on 5 of 12 frames, the late one
    # on 1 of 8; section 1, thirty-fourth session)
    "A1-bend-late": ("ablation/a1.yaml", ["blur.motion_model=quadratic", "tracking.bend_start_iter=50"]),
    "A5-map-bend-late": ("ablation/a5.yaml", ["loss.event_in_tracking=false", "blur.motion_model=quadratic",
                                              "tracking.bend_start_iter=50"]),
    # ... and L_LI in the tracker joining with the bend (against the true map of living_shaky the best
    # tracker, where L_LI from the first iteration drifts; section 1, thirty-fifth session)
    "A2-bend-late": ("ablation/a2.yaml", ["blur.motion_model=quadratic", "tracking.bend_start_iter=50",
                                          "tracking.event_start_iter=50"]),
    "A5-bend-late": ("ablation/a5.yaml", ["blur.motion_model=quadratic", "tracking.bend_start_iter=50",
                                          "tracking.event_start_iter=50"]),
    # the motion inside the exposure held near the constant-velocity prediction's (on office_harsh the
    # frames tracked against keyframe 0 alone shift where the camera turned; section 1, thirty-sixth
    # session; the weight as bend_prior's, not tuned)
    "A1-motion": ("ablation/a1.yaml", ["tracking.motion_prior=3"]),
    "A5-map-bend-late-motion": ("ablation/a5.yaml", ["loss.event_in_tracking=false", "blur.motion_model=quadratic",
                                                     "tracking.bend_start_iter=50", "tracking.motion_prior=3"]),
    # a keyframe at the latest every third frame (keyframes.max_frame_gap, not in the paper): on office_harsh
    # the second keyframe came at frame 9-12 and the frames before it, tracked against keyframe 0's map
    # alone, shifted where the camera turned (section 1, thirty-sixth session)
    "A0-gap": ("ablation/a0.yaml", [_GAP]),
    "A1-gap": ("ablation/a1.yaml", [_GAP]),
    "A5-map-bend-late-gap": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP]),
    "A5-map-bend-late-gap-motion": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP, "tracking.motion_prior=3"]),
    # every non-keyframe tracked again against the final map (tracking.final_retrack, not in the paper): with
    # the scored poses refined on the ground truth the event rows' maps gain 1.7-3.1 dB, A0's 0.7-1.6
    # (section 1, thirty-seventh session)
    "A0-gap-retrack": ("ablation/a0.yaml", [_GAP, _RETRACK]),
    "A1-gap-retrack": ("ablation/a1.yaml", [_GAP, _RETRACK]),
    "A5-map-bend-late-gap-retrack": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP, _RETRACK]),
    # the paper's ladder in the gap form, for its ordering (A1 has no L_LI to keep out of the tracker)
    "A1-bend-late-gap": ("ablation/a1.yaml", [*_MAP_BEND_LATE[1:], _GAP]),
    "A2-map-bend-late-gap": ("ablation/a2.yaml", [*_MAP_BEND_LATE, _GAP]),
    "A3-map-bend-late-gap": ("ablation/a3.yaml", [*_MAP_BEND_LATE, _GAP]),
    "A4-map-bend-late-gap": ("ablation/a4.yaml", [*_MAP_BEND_LATE, _GAP]),
    # office_harsh with the gap: A0-gap and A1-gap beat every event row by 3.6 dB; what L_LI in the BA
    # moves there (section 1, thirty-seventh session)
    "A5-map-bend-late-gap-bapose": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP, "mapping.event_moves=poses"]),
    "A5-map-bend-late-gap-bageo": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP, "mapping.event_moves=geometry"]),
    "A5-map-bend-late-gap-evt1": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP, "loss.lambda_evt=1.0"]),
    # next (section 6, thirty-eighth session): the best form with the retrack, with the BA's lambda_evt 1, and
    # the retrack with L_LI in its tracker (tracking.retrack_event_loss)
    "A2-map-bend-late-gap-retrack": ("ablation/a2.yaml", [*_MAP_BEND_LATE, _GAP, _RETRACK]),
    "A2-map-bend-late-gap-evt1": ("ablation/a2.yaml", [*_MAP_BEND_LATE, _GAP, "loss.lambda_evt=1.0"]),
    "A2-map-bend-late-gap-retrack-evt": ("ablation/a2.yaml", [*_MAP_BEND_LATE, _GAP, _RETRACK, _RETRACK_EVT]),
    "A5-map-bend-late-gap-retrack-evt": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _GAP, _RETRACK, _RETRACK_EVT]),
    # the BA's (and the L_LI retrack's) weight below the paper's 2: 0.5 was the best of 0.25-2 on the three
    # harsh sequences, with the retrack above A0-gap in ATE and PSNR (section 1, thirty-ninth session)
    "A2-map-bend-late-gap-evt05": ("ablation/a2.yaml", [*_MAP_BEND_LATE, _GAP, "loss.lambda_evt=0.5"]),
    "A2-map-bend-late-gap-evt025": ("ablation/a2.yaml", [*_MAP_BEND_LATE, _GAP, "loss.lambda_evt=0.25"]),
    "A2-map-bend-late-gap-retrack-evt05": ("ablation/a2.yaml", _BEST),  # configs/best.yaml until the 45th session
    # the ladder in that form, for the paper's ordering (A1 has no L_LI for the BA or the retrack)
    "A1-bend-late-gap-retrack": ("ablation/a1.yaml", [*_MAP_BEND_LATE[1:], _GAP, _RETRACK]),
    "A3-map-bend-late-gap-retrack-evt05": ("ablation/a3.yaml", _BEST),
    "A4-map-bend-late-gap-retrack-evt05": ("ablation/a4.yaml", _BEST),
    "A5-map-bend-late-gap-retrack-evt05": ("ablation/a5.yaml", _BEST),
    # next (section 6, fortieth session): the frames after a run's last keyframe see unmapped content and
    # score 18-21 dB, so whether a run ends on a keyframe moved A0-gap's PSNR by 1.8 dB between seeds on office_harsh
    # (a keyframe where the map covers under 90 %, or at the last frame); the best form's weight at 0.25;
    # its exposures' overshoot on the mild suite against the motion prior
    "A0-gap-cover": ("ablation/a0.yaml", [_GAP, _COVER]),
    "A2-map-bend-late-gap-retrack-evt05-cover": ("ablation/a2.yaml", [*_BEST, _COVER]),
    "A0-gap-last": ("ablation/a0.yaml", [_GAP, _LAST]),
    "A2-map-bend-late-gap-retrack-evt05-last": ("ablation/a2.yaml", [*_BEST, _LAST]),
    "A2-map-bend-late-gap-retrack-evt025": ("ablation/a2.yaml", [*_BEST, "loss.lambda_evt=0.25"]),
    "A2-map-bend-late-gap-retrack-evt05-motion": ("ablation/a2.yaml", [*_BEST, "tracking.motion_prior=3"]),
    # next (section 6, forty-third session): with every run ending on a keyframe the best form had -49 % ATE
    # at 15 frames, none of it on office_harsh, where lambda_evt 0.25 took the ATE below A0's; the
    # ladder's ends, the lower weight and the motion prior (the mild suite) in that form
    "A1-bend-late-gap-retrack-last": ("ablation/a1.yaml", [*_MAP_BEND_LATE[1:], _GAP, _RETRACK, _LAST]),
    "A5-map-bend-late-gap-retrack-evt05-last": ("ablation/a5.yaml", [*_BEST, _LAST]),
    "A2-map-bend-late-gap-retrack-evt025-last": ("ablation/a2.yaml", [*_BEST, "loss.lambda_evt=0.25", _LAST]),
    "A2-map-bend-late-gap-retrack-evt05-motion-last": ("ablation/a2.yaml", [*_BEST, "tracking.motion_prior=3",
                                                                            _LAST]),
    # the final refinement (poses fixed) without L_LI, which there can only move the map: office_harsh
    # loses 0.7 dB to A0 with the same keyframes and ATE, and halves that at lambda_evt 0.25
    "A2-map-bend-late-gap-retrack-evt05-last-photoref": ("ablation/a2.yaml", [*_BEST, _LAST, _PHOTOREF]),
    # the completion of partly covered pixels in L_LI without gradient into the opacities
    # (events.li_coverage), the suspect for the empty border L_LI in the BA leaves on office_harsh; at the
    # true poses it built a 5.2 dB worse map there (docs/results-log.md section 1, forty-fourth session)
    "A2-map-bend-late-gap-retrack-evt05-last-detach": ("ablation/a2.yaml", [*_BEST, _LAST,
                                                                            "events.li_coverage=detached"]),
    # next (section 6, forty-fifth session): the final refinement without L_LI gained on all three harsh
    # sequences, so it joins the best form (= configs/best.yaml); with lambda_evt 0.25, which also gained on
    # office_harsh; seeds past the image's edges (on the CPU A0 +0.1 dB, the empty share unchanged: last)
    "A2-map-bend-late-gap-retrack-evt05-photoref": ("ablation/a2.yaml", [*_BEST, _PHOTOREF]),  # = best.yaml
    "A2-map-bend-late-gap-retrack-evt025-last-photoref": ("ablation/a2.yaml", [*_BEST, "loss.lambda_evt=0.25",
                                                                               _LAST, _PHOTOREF]),
    "A0-gap-last-margin": ("ablation/a0.yaml", [_GAP, _LAST, _MARGIN]),
    # next (section 6, forty-sixth session): A5 in the best form as it now is, for the ladder's end under
    # the corrected full-size renders (render.scale_eps2d)
    "A5-map-bend-late-gap-retrack-evt05-last-photoref": ("ablation/a5.yaml", [*_BEST, _LAST, _PHOTOREF]),
    "A2-map-bend-late-gap-retrack-evt05-last-photoref-margin": ("ablation/a2.yaml", [*_BEST, _LAST, _PHOTOREF,
                                                                                     _MARGIN]),
    # next (section 6, forty-eighth session): the ladder's middle in that form, so that one batch holds
    # A0-A5 as the table asks (A1 has no L_LI, so its row needs no photometric refinement)
    "A3-map-bend-late-gap-retrack-evt05-last-photoref": ("ablation/a3.yaml", [*_BEST, _LAST, _PHOTOREF]),
    "A4-map-bend-late-gap-retrack-evt05-last-photoref": ("ablation/a4.yaml", [*_BEST, _LAST, _PHOTOREF]),
    # a keyframe when the tracked view is less than 90 % covered by the map (keyframes.min_coverage, not in
    # the paper), the tracker's signal in place of the fixed gap
    "A0-cover": ("ablation/a0.yaml", [_COVER]),
    "A1-cover": ("ablation/a1.yaml", [_COVER]),
    "A5-map-bend-late-cover": ("ablation/a5.yaml", [*_MAP_BEND_LATE, _COVER]),
    # next (section 6, fiftieth session): the ladder with the keyframes re-localised in the final retrack
    # (A0 given the retrack too, so that every row's reported poses get the same last step)
    "A0-gap-retrack-last-kfr": ("ablation/a0.yaml", [_GAP, _RETRACK, _LAST, _KFR]),
    "A1-bend-late-gap-retrack-last-kfr": ("ablation/a1.yaml", [*_MAP_BEND_LATE[1:], _GAP, _RETRACK, _LAST, _KFR]),
    **{f"A{k}-map-bend-late-gap-retrack-evt05-last-photoref-kfr": (f"ablation/a{k}.yaml", [*_BEST, _LAST, _PHOTOREF,
                                                                                         _KFR]) for k in (2, 3, 4, 5)},
    "A2-map-bend-late-gap-retrack-evt05-photoref-kfr": ("ablation/a2.yaml", [*_BEST, _PHOTOREF, _KFR]),
}
# each -kfr row with the global BA at 100 iterations (section 6, fifty-first session; the best form's,
# A2-map-bend-late-gap-retrack-evt05-photoref-kfr-gba, was configs/best.yaml in the fifty-first and fifty-second)
# and at 300 (section 6, fifty-second; the best form's, A2-map-bend-late-gap-retrack-evt05-photoref-kfr-gba300,
# is configs/best.yaml since the fifty-third): suffix -> (override, label addition)
_GLOBAL_BA_ROWS = {"gba": (_GBA, "a global BA"), "gba300": (_GBA300, "a global BA of 300 iterations")}
_KFR_ROWS = [name for name in VARIANTS if name.endswith("-kfr")]
VARIANTS |= {f"{name}-{suffix}": (VARIANTS[name][0], [*VARIANTS[name][1], override])
             for suffix, (override, _) in _GLOBAL_BA_ROWS.items() for name in _KFR_ROWS}
PAPER_ROWS = ("A0", "A1", "A2", "A3", "A4", "A5", "sharp")
LABELS = {"blurred": "blurred input (do nothing)", "A0": "A0 baseline (MonoGS-like)", "A1": "A1 blur model only",
          "A2": "A2 + events (L_LI)", "A3": "A3 + spatial modulation", "A4": "A4 + temporal modulation",
          "A5": "A5 full (ours)", "sharp": "sharp input (upper bound)",
          "A2-map": "A2, L_LI in mapping only", "A3-map": "A3, L_LI in mapping only",
          "A4-map": "A4, L_LI in mapping only", "A5-map": "A5, L_LI in mapping only",
          "A2-track": "A2, L_LI in tracking only", "A5-track": "A5, L_LI in tracking only",
          "A2-bapose": "A2, L_LI moves the BA's poses only", "A5-bapose": "A5, L_LI moves the BA's poses only",
          "A2-geometry": "A2, L_LI moves no colour", "A5-geometry": "A5, L_LI moves no colour",
          "A2-span": "A2, L_LI moves the span only", "A5-span": "A5, L_LI moves the span only",
          "A2-interval": "A2, L_LI per sub-frame bin", "A5-interval": "A5, L_LI per sub-frame bin",
          "A2-sensor": "A2, L_LI at the sensor's resolution", "A5-sensor": "A5, L_LI at the sensor's resolution",
          "A2-gain": "A2, L_LI at a fitted threshold", "A5-gain": "A5, L_LI at a fitted threshold",
          "A2-late": "A2, L_LI from tracking iteration 50", "A5-late": "A5, L_LI from tracking iteration 50",
          "A1-bend": "A1, exposure path bent by a third pose", "A5-bend": "A5, exposure path bent by a third pose",
          "A5-map-bend": "A5-map, exposure path bent by a third pose",
          "A1-bend-late": "A1, bent path, the bend from tracking iteration 50",
          "A5-map-bend-late": "A5-map, bent path, the bend from tracking iteration 50",
          "A2-bend-late": "A2, bent path, the bend and L_LI from tracking iteration 50",
          "A5-bend-late": "A5, bent path, the bend and L_LI from tracking iteration 50",
          "A1-motion": "A1, the exposure's motion held near the prediction's",
          "A5-map-bend-late-motion": "A5-map-bend-late, the exposure's motion held near the prediction's",
          "A0-gap": "A0, a keyframe at least every third frame", "A1-gap": "A1, a keyframe at least every third frame",
          "A5-map-bend-late-gap": "A5-map-bend-late, a keyframe at least every third frame",
          "A5-map-bend-late-gap-motion": "A5-map-bend-late-gap, the exposure's motion held near the prediction's",
          "A0-gap-retrack": "A0-gap, the frames tracked again against the final map",
          "A1-gap-retrack": "A1-gap, the frames tracked again against the final map",
          "A5-map-bend-late-gap-retrack": "A5-map-bend-late-gap, the frames tracked again against the final map",
          "A1-bend-late-gap": "A1-bend-late, a keyframe at least every third frame",
          "A2-map-bend-late-gap": "A2, L_LI in mapping only, bent path from iteration 50, keyframe gap 3",
          "A3-map-bend-late-gap": "A3, L_LI in mapping only, bent path from iteration 50, keyframe gap 3",
          "A4-map-bend-late-gap": "A4, L_LI in mapping only, bent path from iteration 50, keyframe gap 3",
          "A5-map-bend-late-gap-bapose": "A5-map-bend-late-gap, L_LI moves the BA's poses only",
          "A5-map-bend-late-gap-bageo": "A5-map-bend-late-gap, L_LI moves no colour",
          "A5-map-bend-late-gap-evt1": "A5-map-bend-late-gap, lambda_evt 1 in the BA",
          "A2-map-bend-late-gap-retrack": "A2-map-bend-late-gap, the frames tracked again against the final map",
          "A2-map-bend-late-gap-evt1": "A2-map-bend-late-gap, lambda_evt 1 in the BA",
          "A2-map-bend-late-gap-retrack-evt": "A2-map-bend-late-gap, tracked again with L_LI against the final map",
          "A5-map-bend-late-gap-retrack-evt": "A5-map-bend-late-gap, tracked again with L_LI against the final map",
          "A2-map-bend-late-gap-evt05": "A2-map-bend-late-gap, lambda_evt 0.5",
          "A2-map-bend-late-gap-evt025": "A2-map-bend-late-gap, lambda_evt 0.25",
          "A2-map-bend-late-gap-retrack-evt05": "A2-map-bend-late-gap-retrack-evt, lambda_evt 0.5",
          "A1-bend-late-gap-retrack": "A1-bend-late-gap, the frames tracked again against the final map",
          "A3-map-bend-late-gap-retrack-evt05": "A3-map-bend-late-gap-retrack-evt, lambda_evt 0.5",
          "A4-map-bend-late-gap-retrack-evt05": "A4-map-bend-late-gap-retrack-evt, lambda_evt 0.5",
          "A5-map-bend-late-gap-retrack-evt05": "A5-map-bend-late-gap-retrack-evt, lambda_evt 0.5",
          "A0-gap-cover": "A0-gap, and a keyframe where the map covers under 90 % of the view",
          "A2-map-bend-late-gap-retrack-evt05-cover": "the best form, and a keyframe where the map covers under 90 %",
          "A0-gap-last": "A0-gap, and the last frame a keyframe",
          "A2-map-bend-late-gap-retrack-evt05-last": "the best form, and the last frame a keyframe",
          "A2-map-bend-late-gap-retrack-evt025": "the best form at lambda_evt 0.25",
          "A2-map-bend-late-gap-retrack-evt05-motion": "the best form with the motion prior (3)",
          "A1-bend-late-gap-retrack-last": "A1-bend-late-gap-retrack, and the last frame a keyframe",
          "A5-map-bend-late-gap-retrack-evt05-last": "A5 in the best form, and the last frame a keyframe",
          "A2-map-bend-late-gap-retrack-evt025-last": "the best form at lambda_evt 0.25, and the last frame a keyframe",
          "A2-map-bend-late-gap-retrack-evt05-motion-last":
              "the best form with the motion prior, and the last frame a keyframe",
          "A2-map-bend-late-gap-retrack-evt05-last-photoref":
              "the best form, the last frame a keyframe, the final refinement without L_LI",
          "A2-map-bend-late-gap-retrack-evt05-last-detach":
              "the best form, the last frame a keyframe, L_LI's completion without gradient into opacity",
          "A2-map-bend-late-gap-retrack-evt05-photoref": "the best form, the final refinement without L_LI",
          "A2-map-bend-late-gap-retrack-evt025-last-photoref":
              "the best form at lambda_evt 0.25, the last frame a keyframe, the final refinement without L_LI",
          "A0-gap-last-margin": "A0-gap-last, seeds 5 % past the image's edges",
          "A5-map-bend-late-gap-retrack-evt05-last-photoref":
              "A5 in the best form, the last frame a keyframe, the final refinement without L_LI",
          "A2-map-bend-late-gap-retrack-evt05-last-photoref-margin":
              "the best form, the last frame a keyframe, the final refinement without L_LI, seeds past the edges",
          "A3-map-bend-late-gap-retrack-evt05-last-photoref":
              "A3 in the best form, the last frame a keyframe, the final refinement without L_LI",
          "A4-map-bend-late-gap-retrack-evt05-last-photoref":
              "A4 in the best form, the last frame a keyframe, the final refinement without L_LI",
          "A0-cover": "A0, a keyframe where the map covers under 90 % of the view",
          "A1-cover": "A1, a keyframe where the map covers under 90 % of the view",
          "A5-map-bend-late-cover": "A5-map-bend-late, a keyframe where the map covers under 90 % of the view",
          "A0-gap-retrack-last-kfr": "A0-gap-last, every frame (keyframes too) tracked again against the final map",
          "A1-bend-late-gap-retrack-last-kfr": "A1-bend-late-gap-retrack-last, the keyframes tracked again too",
          **{f"A{k}-map-bend-late-gap-retrack-evt05-last-photoref-kfr":
             f"A{k} in the best form, the last frame a keyframe, the final refinement without L_LI, the keyframes "
             "tracked again" for k in (2, 3, 4, 5)},
          "A2-map-bend-late-gap-retrack-evt05-photoref-kfr":
              "the best form, the final refinement without L_LI, the keyframes tracked again"}
LABELS |= {f"{name}-{suffix}": f"{LABELS[name]}, {label}" for suffix, (_, label) in _GLOBAL_BA_ROWS.items()
           for name in _KFR_ROWS}
