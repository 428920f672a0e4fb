"""Rim photos of the unseen dev2 set (seeds 1012-1016) whose rim was taken wrongly, rendered again
from their scenes at full size (the soft/crisp reads are in photo px): each one a general rule of
rectify.rim (see docs/rectification.md, session 5)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from chladni_vision.rectify import rectify
from chladni_vision.synthetic import render
from chladni_vision.synthetic.scene import scene_from_dict

# (dev2 rim photo, why it failed, centre tolerance px, radius tolerance %, seed, scene)
CASES = [
    ("rim0042", "hard lamp: the plate inside an outline crisp along the shadow's far edge on white card", 1.0, 0.5, 2327999596,
     '{"model":"free-plate","m":6,"n":1,"phi_deg":55.21709715876138,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":120.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":120.0}},"camera":{"image_size":[1350,1800],"camera_matrix":[[1372.5368133786942,0.0,674.5],[0.0,1372.5368133786942,899.5],[0.0,0.0,1.0]],"dist_coeffs":[-0.06569414955330348,0.018426732783249813,-0.0001307254738456334,0.00016782420236530256,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":31.67635543643742,"tilt_azimuth_deg":132.25442408943712,"roll_deg":177.1987245351549,"fill":0.6148508724498835,"distance_mm":null,"target_mm":[9.595856412705329,-0.06589156892279714]},"sand":{"particles":"nodes","n_grains":10880,"line_width_over_a":0.05648988338131569,"width_variation":0.1857546031627518,"raggedness":0.978426858858997,"clump_fraction":0.2740640559711421,"stray_fraction":0.1662605375493784,"settling":0.9341001135809391,"spill_fraction":0.02545454317587021,"grain_mm":0.2623710687690301,"grain_size_spread":0.21336787992921755,"colour":"white","colour_spread":0.21375012590368142,"continuous":0.0},"superposition":null,"look":{"plate":"black-steel","table":"wood","clutter":7,"ring_mm":null,"bolt_mm":null,"frame":"white-card","wear":0.4161639221052288,"centre_bolt":false},"degrade":{"defocus_px":1.7712594394384111,"motion_px":1.184057080032423,"motion_angle_deg":40.69978942916164,"lens_blur_px":0.6038191703715788,"vignetting":0.47090943244597727,"light_gradient":0.22379480264358098,"light_angle_deg":312.75380077026466,"glare":0.20235774413619348,"streaks":1,"exposure":0.8531741781774034,"noise":4.316648595194962,"white_balance_error":0.07918829110448808,"sharpen":0.6601162904482735,"jpeg_quality":92,"hard_light":0.7459826754786033,"phone":0.0}}'),
    ("rim0038", "a bevelled grey ring with bolts round a black skin, in a soft shadow: the band's first departure on the bevel", 1.0, 0.5, 3319036182,
     '{"model":"clamped-membrane","m":6,"n":3,"phi_deg":308.1532329027246,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":160.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":160.0}},"camera":{"image_size":[1350,1800],"camera_matrix":[[2054.499798267789,0.0,674.5],[0.0,2054.499798267789,899.5],[0.0,0.0,1.0]],"dist_coeffs":[-0.05113343973594013,-0.011075258974788775,3.105389125937276e-05,-1.5719734167639165e-05,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":5.837340268211841,"tilt_azimuth_deg":70.03700694071512,"roll_deg":-93.37413508066669,"fill":0.8037896912708654,"distance_mm":null,"target_mm":[-8.667008005605545,2.896813296246046]},"sand":{"particles":"nodes","n_grains":12407,"line_width_over_a":0.04275527264971536,"width_variation":0.24745375546603623,"raggedness":0.3893681331091605,"clump_fraction":0.10367690374916717,"stray_fraction":0.07402559377061928,"settling":0.7530363708375999,"spill_fraction":0.007620799008510831,"grain_mm":0.37782662591048066,"grain_size_spread":0.21942433424042496,"colour":"gold","colour_spread":0.08803158461326588,"continuous":0.0},"superposition":null,"look":{"plate":"black-rubber","table":"white-paper","clutter":6,"ring_mm":null,"bolt_mm":null,"frame":"white-card","wear":0.20898274057486055,"centre_bolt":false},"degrade":{"defocus_px":0.2779944488171109,"motion_px":0.10601089830641297,"motion_angle_deg":82.6438457389117,"lens_blur_px":0.6379730432605868,"vignetting":0.35122358125241854,"light_gradient":0.26675533040535754,"light_angle_deg":70.14598257960634,"glare":0.0,"streaks":0,"exposure":0.6858691980912444,"noise":3.1486340447463306,"white_balance_error":0.03847909451947511,"sharpen":0.5426848238342021,"jpeg_quality":79,"hard_light":0.0,"phone":0.0}}'),
    ("rim0034", "a translucent skin about as grey as its ring (10 grey levels): the ring's inner edge on 0.43 of the angles", 2.0, 1.5, 2722354164,
     '{"model":"clamped-membrane","m":2,"n":2,"phi_deg":354.4466455600164,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":160.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":160.0}},"camera":{"image_size":[1800,1350],"camera_matrix":[[1854.8262709724092,0.0,899.5],[0.0,1854.8262709724092,674.5],[0.0,0.0,1.0]],"dist_coeffs":[0.06685695847024031,-0.0029688212037482643,0.00010434375168191348,-7.539095031372263e-05,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":35.62180111013324,"tilt_azimuth_deg":56.229354535442305,"roll_deg":43.4356349381863,"fill":0.6480943233638474,"distance_mm":null,"target_mm":[0.8989361448391046,-7.878622391491622]},"sand":{"particles":"nodes","n_grains":9574,"line_width_over_a":0.04309739574068707,"width_variation":0.22292237528757655,"raggedness":0.22523237680948505,"clump_fraction":0.0220776964739815,"stray_fraction":0.14859488474819318,"settling":0.73612623745693,"spill_fraction":0.015834421736961528,"grain_mm":0.5766040667826744,"grain_size_spread":0.2700034889647024,"colour":"green","colour_spread":0.16921309182562277,"continuous":0.0},"superposition":null,"look":{"plate":"drum-clear","table":"green-mat","clutter":1,"ring_mm":null,"bolt_mm":null,"frame":"black-board","wear":0.0,"centre_bolt":false},"degrade":{"defocus_px":0.6212252585403781,"motion_px":0.15175443602197713,"motion_angle_deg":0.7281299730531332,"lens_blur_px":0.4761468630487096,"vignetting":0.2892014318781998,"light_gradient":0.10593415141198803,"light_angle_deg":172.98697280770207,"glare":0.5742814663994836,"streaks":0,"exposure":0.8894100098683233,"noise":3.845618924753458,"white_balance_error":0.0837453143838281,"sharpen":0.0,"jpeg_quality":72,"hard_light":0.0,"phone":0.7465176707931117}}'),
    ("rim0050", "a disc beside the plate fits 0.82, the plate's sand-broken edge 0.54 at 3.6x its area", 1.0, 0.5, 334945550,
     '{"model":"simply-supported-plate","m":2,"n":4,"phi_deg":30.002891154558373,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":100.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":100.0}},"camera":{"image_size":[1350,1800],"camera_matrix":[[2174.5044604937116,0.0,674.5],[0.0,2174.5044604937116,899.5],[0.0,0.0,1.0]],"dist_coeffs":[0.001131753418025766,-0.00012639113459631806,-0.00010927577410173639,0.00014266150288708168,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":31.546490361308912,"tilt_azimuth_deg":92.98506394151977,"roll_deg":64.31256754078356,"fill":0.5609989183595809,"distance_mm":null,"target_mm":[2.576285517862156,4.12786314575276]},"sand":{"particles":"nodes","n_grains":14891,"line_width_over_a":0.04324103062062375,"width_variation":0.24099946002098396,"raggedness":0.6963186435775439,"clump_fraction":0.20125341752797993,"stray_fraction":0.12648898144483345,"settling":0.6422783762192651,"spill_fraction":0.006848869988032893,"grain_mm":0.5261182036470164,"grain_size_spread":0.34285125486121537,"colour":"white","colour_spread":0.23357375119601342,"continuous":0.616608863918383},"superposition":null,"look":{"plate":"black-steel","table":"white-paper","clutter":3,"ring_mm":null,"bolt_mm":null,"frame":"wood","wear":0.0,"centre_bolt":false},"degrade":{"defocus_px":1.3875483257716037,"motion_px":1.2295526932366785,"motion_angle_deg":9.468197701640115,"lens_blur_px":0.36980155906246925,"vignetting":0.2902464818491502,"light_gradient":0.23934640275472746,"light_angle_deg":265.49146194658607,"glare":0.5429885702925212,"streaks":2,"exposure":0.6935488673206167,"noise":3.964301462156757,"white_balance_error":0.08843470550494029,"sharpen":0.05463322790585643,"jpeg_quality":79,"hard_light":0.0,"phone":0.0}}'),
    ("rim0041", "brushed aluminium in a soft halo on white paper, as grey as the halo beside it: no region border", 1.5, 0.5, 2174626608,
     '{"model":"simply-supported-plate","m":5,"n":0,"phi_deg":136.6834724228585,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":200.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":200.0}},"camera":{"image_size":[1350,1800],"camera_matrix":[[1809.661042868382,0.0,674.5],[0.0,1809.661042868382,899.5],[0.0,0.0,1.0]],"dist_coeffs":[0.04801456215656727,-0.0012032002756389515,2.489505554812797e-05,5.2225214134878085e-05,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":11.657040712839777,"tilt_azimuth_deg":136.61803055452327,"roll_deg":-32.181337082350296,"fill":0.6698197364882922,"distance_mm":null,"target_mm":[0.7323743505187452,-4.142865608148719]},"sand":{"particles":"nodes","n_grains":23829,"line_width_over_a":0.038586939720284825,"width_variation":0.3888332020607007,"raggedness":0.5524545618776318,"clump_fraction":0.03460785148741247,"stray_fraction":0.0667148444775428,"settling":0.703127438177987,"spill_fraction":0.016546515036374526,"grain_mm":0.21697958572574502,"grain_size_spread":0.4957313070128601,"colour":"pepper","colour_spread":0.14545751888205866,"continuous":0.0},"superposition":null,"look":{"plate":"brushed-aluminium","table":"white-paper","clutter":1,"ring_mm":null,"bolt_mm":null,"frame":"white-card","wear":0.7752502784330814,"centre_bolt":false},"degrade":{"defocus_px":1.7641697859270884,"motion_px":1.082592151151381,"motion_angle_deg":25.810610274407992,"lens_blur_px":0.792060861930524,"vignetting":0.4969522598103571,"light_gradient":0.1528397992494792,"light_angle_deg":64.64839462231565,"glare":0.40007365707632897,"streaks":1,"exposure":0.9391220716303366,"noise":5.865035151799389,"white_balance_error":0.06118944577327891,"sharpen":0.0,"jpeg_quality":70,"hard_light":0.0,"phone":0.4392027338740593}}'),
    ("rim0024", "white paint in a soft halo: the full-resolution outermost step on the penumbra's ramp", 1.0, 0.5, 2614883583,
     '{"model":"simply-supported-plate","m":4,"n":0,"phi_deg":135.93626449602462,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":150.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":150.0}},"camera":{"image_size":[1800,1350],"camera_matrix":[[1295.178667675785,0.0,899.5],[0.0,1295.178667675785,674.5],[0.0,0.0,1.0]],"dist_coeffs":[-0.11559525888998272,0.0035983426910660117,0.0001318102061376618,-0.00017666336512094528,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":38.21548524652442,"tilt_azimuth_deg":15.859798063832358,"roll_deg":-130.6780671490041,"fill":0.5288913441179846,"distance_mm":null,"target_mm":[-18.628670362780323,2.8538094426379796]},"sand":{"particles":"nodes","n_grains":9425,"line_width_over_a":0.048213694939643205,"width_variation":0.47487937391934765,"raggedness":0.21301986534694103,"clump_fraction":0.0740646570282543,"stray_fraction":0.07156424785283405,"settling":0.7947640371526626,"spill_fraction":0.018190850387568246,"grain_mm":0.4116097967952669,"grain_size_spread":0.4451397726898082,"colour":"blue","colour_spread":0.08177763007999145,"continuous":0.0},"superposition":null,"look":{"plate":"white-paint","table":"white-paper","clutter":5,"ring_mm":null,"bolt_mm":null,"frame":"white-card","wear":0.0,"centre_bolt":false},"degrade":{"defocus_px":0.7243845900407004,"motion_px":1.7488122477423065,"motion_angle_deg":152.00073048347528,"lens_blur_px":0.31769897512599216,"vignetting":0.0581013415544992,"light_gradient":0.2824584309141166,"light_angle_deg":279.40541001398117,"glare":0.3136230744011684,"streaks":0,"exposure":0.8902349631213456,"noise":4.3223617404409005,"white_balance_error":0.04200233392610329,"sharpen":0.4670753360147717,"jpeg_quality":87,"hard_light":0.0,"phone":0.0}}'),
]


@pytest.mark.slow
@pytest.mark.parametrize("stem,why,centre_px,radius_pct,seed,scene", CASES, ids=[c[0] for c in CASES])
def test_unseen_rim_photo(stem, why, centre_px, radius_pct, seed, scene):
    """Before session 5: rim0042 24 px off (+14 % radius: the outline of plate and shadow),
    rim0038 63 px (the bevel), rim0034 +10 % radius (the ring's outer edge; then 2.6 px before
    the centre was the mean of the two edges'), rim0050 527 px
    (the disc beside the plate), rim0041 48 px (+8 % radius: the halo's outline), rim0024 4.4 px
    (the full-resolution read on the halo's ramp)."""
    import cv2

    r = render(scene_from_dict(json.loads(scene)), seed=seed)
    grey = cv2.imdecode(np.frombuffer(r.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    rect = rectify(grey, r.rig, r.camera)
    assert rect and rect.method == "rim", rect.reason
    tp = r.truth["plate"]
    assert np.hypot(*np.subtract(rect.plate_center_px, tp["center_px"])) < centre_px, why
    assert abs(rect.plate_radius_px / tp["radius_px"] - 1.0) < radius_pct / 100.0, why


# fresh rim0023 (seed 972 set): grey steel in a soft halo on wood, no pattern to see (d' 0.4).
FRESH_23 = (2, 1360070757,
            '{"model":"simply-supported-plate","m":6,"n":2,"phi_deg":94.84134356554492,"nu":0.3,"hub_ratio":null,"mix_deg":0.0,"radius_mm":200.0,"rig":{"plate":{"shape":"circle","center_mm":[0.0,0.0],"radius_mm":200.0}},"camera":{"image_size":[1350,1800],"camera_matrix":[[1863.4808042972961,0.0,674.5],[0.0,1863.4808042972961,899.5],[0.0,0.0,1.0]],"dist_coeffs":[0.022798671254988523,0.00010245959620642718,-5.604579903333724e-05,-0.00018346794189975858,0.0],"rms_px":null,"synthetic":true},"pose":{"tilt_deg":22.270702668274293,"tilt_azimuth_deg":40.00136162069366,"roll_deg":-23.616591834571693,"fill":0.5973232180472985,"distance_mm":null,"target_mm":[1.9572168214395735,9.91167693455294]},"sand":{"particles":"nodes","n_grains":11786,"line_width_over_a":0.04655742565123861,"width_variation":0.5312626572331729,"raggedness":0.529271454860031,"clump_fraction":0.14187928415661005,"stray_fraction":0.09327986636926915,"settling":0.7107981755432144,"spill_fraction":0.013331755029913838,"grain_mm":0.3855332733967862,"grain_size_spread":0.3659793169432065,"colour":"coffee","colour_spread":0.24643027679293472,"continuous":0.0},"superposition":null,"look":{"plate":"grey-steel","table":"wood","clutter":1,"ring_mm":null,"bolt_mm":null,"frame":"white-card","wear":0.8142436526741658,"centre_bolt":false},"degrade":{"defocus_px":0.8281175245780399,"motion_px":1.4365186922717788,"motion_angle_deg":140.0463331899382,"lens_blur_px":0.5673329638138711,"vignetting":0.2577939913629613,"light_gradient":0.2838778935271102,"light_angle_deg":38.01666938130268,"glare":0.0052331839533319435,"streaks":2,"exposure":0.8561496431250966,"noise":3.8116717660862536,"white_balance_error":0.09007863001202293,"sharpen":0.3796113618035308,"jpeg_quality":78,"hard_light":0.0,"phone":0.0}}')


@pytest.mark.slow
def test_texture_without_a_pattern_decides_no_pose():
    """The half-turn votes read texture here (0.083 / 0.085, both for the wrong pose: 61 px off
    with the rim right to 1 px); the wrong pose's centre is no local maximum of the correlation
    (margins -0.12 / -0.16), so the vote is undecided and the aim rule takes the right one."""
    import cv2

    tol_px, seed, scene = FRESH_23
    r = render(scene_from_dict(json.loads(scene)), seed=seed)
    grey = cv2.imdecode(np.frombuffer(r.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    rect = rectify(grey, r.rig, r.camera)
    assert rect and rect.details["pose_choice"] != "point symmetry of the pattern"
    assert np.hypot(*np.subtract(rect.plate_center_px, r.truth["plate"]["center_px"])) < tol_px


def test_symmetry_choice_needs_a_local_maximum():
    """Votes for a pose decide only when that pose's centre beats the points around it."""
    from chladni_vision.rectify.rim import _symmetry_choice

    assert _symmetry_choice((0.3, 0.3, 0.1, -0.2)) == 0
    assert _symmetry_choice((-0.3, -0.3, -0.2, 0.1)) == 1
    assert _symmetry_choice((0.3, 0.3, -0.1, 0.2)) is None      # pose 0's centre no maximum
    assert _symmetry_choice((0.02, 0.02, 0.1, 0.1)) is None     # votes too small


@pytest.mark.slow
def test_a_sand_ring_inside_a_soft_edged_plate_is_not_the_plate(tmp_path):
    """An independent render (benchmarks/alt_render.py --seed 11, rim-only photo 6: a clamped
    membrane (2, 3) on brushed aluminium with a contact shadow right at its edge). The plate's
    own edge is soft, so the search looks for a crisp step inside it; the outermost sand ring
    (0.785 a) is one. A halo reaches a few % past the plate, so a crisp ring at 0.78 of it is
    a nodal circle: the plate stays the outline (radius was 482 px for 614)."""
    import importlib.util
    import sys
    from pathlib import Path

    import cv2

    bench = Path(__file__).resolve().parents[1] / "benchmarks"
    spec = importlib.util.spec_from_file_location("alt_render_t", bench / "alt_render.py")
    alt = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = alt
    spec.loader.exec_module(alt)
    if not alt.REFERENCE.is_dir():
        pytest.skip("reference values (../shared/reference) not available")
    truth = alt.render_one((6, 12, tmp_path, False, (3000, 2000)))  # rim-only photos use seed + 1
    assert truth["model"] == "clamped-membrane" and truth["circles"] == 3
    grey = cv2.imread(str(tmp_path / "rim0006.jpg"), cv2.IMREAD_GRAYSCALE)
    rect = rectify(grey, None, None)
    assert rect and rect.method == "rim", rect.reason
    assert np.hypot(*np.subtract(rect.plate_center_px, truth["plate_center_px"])) < 5.0  # no camera: ~3 px
    # 1.1 % small (the bevel line drawn 1.2 mm inside the edge); the sand ring is 22 % small.
    assert abs(rect.plate_radius_px / truth["plate_radius_px"] - 1.0) < 0.02
