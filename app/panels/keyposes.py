"""Key poses panel: the Remark Sequence [1..p] with a thumbnail each; mark, reorder, delete, jump,
and 'suggest key poses' for the query range."""

from __future__ import annotations

from imgui_bundle import imgui

from app.panels.common import help_marker, pose_u32
from app.state.text import shown


def draw(ui, state) -> None:
    if not ui.begin("Key poses"):
        imgui.end()
        return
    if imgui.button("Mark new pose (K)"):
        state.mark_new_pose()
    ui.mark("mark_pose")
    imgui.same_line()
    imgui.set_next_item_width(5 * imgui.get_font_size())
    _, ui.suggest_p = imgui.input_int("poses##p", ui.suggest_p)
    if imgui.is_item_hovered():
        imgui.set_tooltip("how many key poses Suggest proposes")
    ui.suggest_p = max(1, min(ui.suggest_p, 10))
    imgui.same_line()
    if imgui.button("Suggest"):
        state.suggest_poses(ui.suggest_p)
    ui.mark("suggest_poses")
    help_marker("Suggest proposes that many poses for the query clip range (each cycle's phases on a\n"
                "periodic clip, else cluster centres), in time order. Ctrl+Z brings your own poses back.")
    if state.session.key_poses and imgui.small_button("clear all"):
        state.clear_poses()
    if state.session.query_clip:
        imgui.same_line()
        imgui.text_disabled(f"on {shown(state.session.query_clip)}")
    if not state.session.key_poses:
        imgui.text_wrapped("Scrub to a characteristic pose and press K (or 'Mark new pose'). "
                           "Mark the poses in the order they happen.")
    imgui.begin_child("poses")
    q = state.session.query_entry
    motion = state.playback.motion if state.playback.selected == q else (
        state.library.motions.get(state.library.entry_abs(q)) if q is not None else None)
    for k, kp in enumerate(state.session.key_poses):
        imgui.push_id(k)
        if ui.scene is not None and motion is not None:
            tex = ui.scene.thumbnail(motion, kp.frames[0], k + 1)
            if imgui.image_button("thumb", imgui.ImTextureRef(tex), imgui.ImVec2(56, 56),
                                  imgui.ImVec2(0, 1), imgui.ImVec2(1, 0)):
                state.jump_to_pose(k)
            if imgui.is_item_hovered():
                imgui.set_tooltip("jump to this pose")
            imgui.same_line()
        imgui.begin_group()
        dl = imgui.get_window_draw_list()
        p = imgui.get_cursor_screen_pos()
        dl.add_rect_filled(p, imgui.ImVec2(p.x + 10, p.y + 14), pose_u32(k + 1))
        imgui.dummy(imgui.ImVec2(12, 14))
        imgui.same_line()
        imgui.text(f"Pose {k + 1}")
        imgui.same_line()
        if imgui.small_button("+ex"):
            state.mark_example(k)
        if imgui.is_item_hovered():
            imgui.set_tooltip(f"mark the current frame as another example of pose {k + 1}")
        imgui.same_line()
        if imgui.arrow_button("up", imgui.Dir.up):
            state.move_pose(k, k - 1)
        imgui.same_line()
        if imgui.arrow_button("down", imgui.Dir.down):
            state.move_pose(k, k + 1)
        imgui.same_line()
        if imgui.small_button("del"):
            state.delete_pose(k)
            imgui.end_group()
            imgui.pop_id()
            break
        right = imgui.get_cursor_screen_pos().x + imgui.get_content_region_avail().x
        for j, f in enumerate(kp.frames):
            if j:  # chips wrap onto the next line when the panel is narrow
                chip = imgui.calc_text_size(str(f)).x + 2 * imgui.get_style().frame_padding.x
                last = imgui.get_item_rect_max().x
                if last + imgui.get_style().item_spacing.x + chip < right:
                    imgui.same_line()
            if imgui.small_button(f"{f}##f{j}"):
                state.jump_to_pose(k, j)
            if imgui.is_item_hovered():
                imgui.set_tooltip("jump to this frame (right-click: remove this example)")
            if imgui.is_item_clicked(imgui.MouseButton_.right):
                state.delete_example(k, j)
                break
        imgui.end_group()
        imgui.separator()
        imgui.pop_id()
    imgui.end_child()
    imgui.end()
