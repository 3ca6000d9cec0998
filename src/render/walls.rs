//! The user's walls on screen: one texel per cell, redrawn when the walls change, and the box
//! tool's rectangle while it is drawn.

use crate::fluid::FluidGrid;
use crate::input::{PointerState, Tool, ToolSettings};
use bevy::asset::RenderAssetUsages;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Startup, spawn_wall_sprite)
        .add_systems(PostUpdate, (update_wall_sprite, draw_box_preview));
}

/// The sprite the walls are drawn into.
#[derive(Component)]
struct WallSprite;

/// Wall colour: a warm stone grey, opaque.
const STONE: [u8; 4] = [138, 128, 112, 255];

fn spawn_wall_sprite(mut commands: Commands) {
    commands.spawn((
        WallSprite,
        Sprite::default(),
        Transform::from_xyz(0.0, 0.0, 0.8),
        Visibility::Hidden,
    ));
}

/// The walls as RGBA8 sRGB pixels, one per cell, rows from the top.
fn wall_pixels(walls: &crate::sim::Walls) -> Vec<u8> {
    let mut data = vec![0u8; walls.nx * walls.ny * 4];
    for j in 0..walls.ny {
        for i in 0..walls.nx {
            if walls.cells[i + j * walls.nx] {
                let px = ((walls.ny - 1 - j) * walls.nx + i) * 4;
                data[px..px + 4].copy_from_slice(&STONE);
            }
        }
    }
    data
}

fn update_wall_sprite(
    grid: Option<Res<FluidGrid>>,
    mut sprite: Query<(&mut Sprite, &mut Transform, &mut Visibility), With<WallSprite>>,
    mut images: ResMut<Assets<Image>>,
    mut drawn: Local<Option<(usize, usize, usize, u64)>>,
) {
    let (Some(grid), Ok((mut sprite, mut transform, mut visibility))) = (grid, sprite.single_mut())
    else {
        return;
    };
    let walls = &grid.0.walls;
    if !walls.any() {
        *visibility = Visibility::Hidden;
        *drawn = None;
        return;
    }
    let key = (walls.nx, walls.ny, walls.count, walls.version);
    if *drawn == Some(key) {
        return;
    }
    *drawn = Some(key);
    let mut image = Image::new(
        Extent3d {
            width: walls.nx as u32,
            height: walls.ny as u32,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        wall_pixels(walls),
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    );
    image.sampler = bevy::image::ImageSampler::nearest();
    if let Some(mut old) = images.get_mut(&sprite.image) {
        *old = image;
    } else {
        sprite.image = images.add(image);
    }
    let size = Vec2::new(walls.nx as f32, walls.ny as f32) * walls.cell_size;
    sprite.custom_size = Some(size);
    transform.translation = (size * 0.5).extend(0.8);
    *visibility = Visibility::Visible;
}

fn draw_box_preview(
    tools: Option<Res<ToolSettings>>,
    pointer: Option<Res<PointerState>>,
    mut gizmos: Gizmos,
) {
    let (Some(tools), Some(pointer)) = (tools, pointer) else {
        return;
    };
    if tools.tool != Tool::WallBox {
        return;
    }
    if let (Some(a), Some(b)) = (pointer.box_start, pointer.world) {
        gizmos.rect_2d(
            Isometry2d::from_translation((a + b) * 0.5),
            (b - a).abs(),
            Color::srgb(0.85, 0.8, 0.7),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_cells_are_opaque_stone_with_the_top_row_first() {
        let mut w = crate::sim::Walls::new(4, 3, 0.1);
        w.set(1, 1, true);
        let px = wall_pixels(&w);
        // Row j = 1 of 3 is the middle row from the top too; column 1.
        assert_eq!(&px[(4 + 1) * 4..(4 + 2) * 4], &STONE);
        assert_eq!(px.iter().filter(|&&b| b == 255).count(), 1);
    }
}
